"""``python -m mbi_cli.hardware``: a device emulator in its own process (see ``--help``)."""

import sys

from mbi_cli.hardware.emulator import main

sys.exit(main())
