"""An importer's demonstrations, checked against the CSV path: the same reference model."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mbi_cli import pipeline
from mbi_cli.llr import LLR


def assert_fits_like_csv(imported: Path, original: Path, config, folder: Path) -> Path:
    """The reference fitted from ``imported`` (a demonstrations file) is, array for array, the
    one fitted from ``original``'s demonstrations exported to CSV and imported back (so any
    run from it does what the CSV path's would). Returns the former reference's path."""
    csv = folder / "twin.csv"
    pipeline.export_demos_file(original, csv)
    pipeline.import_demos_file(csv, config, folder / "twin.h5")
    refs = []
    pairs = ((imported, folder / "imported-ref.h5"), (folder / "twin.h5", folder / "twin-ref.h5"))
    for demos, ref in pairs:
        pipeline.fit_reference(demos, config, ref)
        refs.append(LLR.load(ref))
    np.testing.assert_array_equal(refs[0].inputs, refs[1].inputs)
    np.testing.assert_array_equal(refs[0].outputs, refs[1].outputs)
    return folder / "imported-ref.h5"
