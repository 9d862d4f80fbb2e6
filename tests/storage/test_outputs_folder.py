"""A folder output (an exported dataset) is replaced whole: a build that fails leaves the old
folder as it was and no temporary behind; only a folder of its own kind is replaced."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbi_cli.errors import OutputError
from mbi_cli.storage.outputs import replace_folder


def _ours(p: Path) -> bool:
    return (p / "marker").is_file()


def _build(content: str):
    def build(folder: Path) -> None:
        (folder / "marker").write_text(content)

    return build


def _fail(folder: Path) -> None:
    (folder / "marker").write_text("half")
    raise OSError(28, "No space left on device")


def test_a_failed_build_keeps_the_old_folder_and_leaves_nothing(tmp_path):
    target = tmp_path / "sub" / "ds"  # its parent is made
    kw = {"overwrite": True, "replaceable": _ours, "kind": "a test dataset"}
    assert replace_folder(target, _build("one"), "test dataset", **kw) == target
    with pytest.raises(OutputError, match=r"cannot write the test dataset .*No space left"):
        replace_folder(target, _fail, "test dataset", **kw)
    assert (target / "marker").read_text() == "one"
    replace_folder(target, _build("two"), "test dataset", **kw)
    assert (target / "marker").read_text() == "two"
    assert sorted(p.name for p in target.parent.iterdir()) == ["ds"]
    with pytest.raises(OutputError, match="exists already"):
        replace_folder(target, _build("three"), "test dataset", **{**kw, "overwrite": False})
    other = tmp_path / "other"
    other.mkdir()
    with pytest.raises(OutputError, match="is not a test dataset"):
        replace_folder(other, _build("x"), "test dataset", **kw)
    assert list(other.iterdir()) == []


def test_a_failed_rename_into_place_puts_the_old_folder_back(tmp_path, monkeypatch):
    import os

    from mbi_cli.storage import outputs

    target = tmp_path / "ds"
    kw = {"overwrite": True, "replaceable": _ours, "kind": "a test dataset"}
    replace_folder(target, _build("one"), "test dataset", **kw)
    real = os.replace

    def failing(src, dst):  # the new folder cannot be renamed into place
        if str(src).endswith(".tmp"):
            raise OSError(5, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", failing)
    with pytest.raises(OutputError, match="Input/output error"):
        replace_folder(target, _build("two"), "test dataset", **kw)
    assert (target / "marker").read_text() == "one"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
