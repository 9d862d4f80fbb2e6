"""``write_atomic`` refuses an output larger than the free space of its real folder before it
writes a byte: no mount, no fake file system. The output's bytes are a read-only map of a
sparse file whose size is beyond the disk's free space (it takes no space itself), and the
writer runs under a 1 MB file-size limit, so a writer without the check fails on that limit
instead of filling the disk (a different message, and the test says which one it got)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

_WRITE_MORE_THAN_IS_FREE = """
import mmap, os, resource, signal, sys
from mbi_cli.errors import OutputError
from mbi_cli.storage.outputs import write_atomic
target, sparse = sys.argv[1], sys.argv[2]
vfs = os.statvfs(os.path.dirname(target))
size = 2 * vfs.f_bavail * vfs.f_frsize + 2**30  # room for other writers freeing space meanwhile
with open(sparse, "wb") as fh:
    fh.truncate(size)
with open(sparse, "rb") as fh:
    data = memoryview(mmap.mmap(fh.fileno(), size, prot=mmap.PROT_READ))
print(size)
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (2**20, 2**20))
try:
    write_atomic(target, data, "test file")
except OutputError as exc:
    print(exc)
write_atomic(target + ".small", b"small", "test file")  # what fits is written
"""


def test_an_output_larger_than_the_free_space_is_refused_before_writing(tmp_path: Path):
    target = tmp_path / "out" / "blob.h5"
    target.parent.mkdir()
    target.write_bytes(b"old")
    r = subprocess.run(
        [sys.executable, "-c", _WRITE_MORE_THAN_IS_FREE, str(target), str(tmp_path / "sparse")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    size, message = r.stdout.splitlines()
    assert message.startswith(f"{target}: not enough disk space for the test file ({size} bytes, ")
    assert message.endswith(f" free in {target.parent}); the previous file is unchanged")
    assert target.read_bytes() == b"old"
    # nothing was started: no temporary file, no lock left, the small file written
    assert sorted(p.name for p in target.parent.iterdir()) == ["blob.h5", "blob.h5.small"]
    assert (target.parent / "blob.h5.small").read_bytes() == b"small"
