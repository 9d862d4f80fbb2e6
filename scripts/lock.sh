#!/usr/bin/env bash
# Regenerate constraints.txt: a fresh venv, the newest versions pyproject's bounds admit, then
# pin what got installed. Run the whole suite with the new set (.ci/run) before committing it.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=$(mktemp -d /tmp/mbi-lock.XXXXXX)
trap 'rm -rf "$venv"' EXIT
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
PIP_CONSTRAINT= "$venv/bin/python" -m pip install --quiet '.[test]'
{
  echo "# The tested set: every package (and version) the suite passed with on Python 3.11, Linux x86_64."
  echo "# Use:  python -m pip install -c constraints.txt '.[test]'   (or PIP_CONSTRAINT=constraints.txt)"
  echo "# .ci/run installs with it. Regenerate after a deliberate upgrade: scripts/lock.sh"
  "$venv/bin/python" -m pip freeze --exclude-editable | grep -v '^mbi-cli'
} > constraints.txt
echo "constraints.txt: $(grep -vc '^#' constraints.txt) packages pinned"
