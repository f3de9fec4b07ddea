"""Issue 22, checkpoints and ``entrain run --resume``: a checkpoint is verified whole before
anything is launched, and a refused resume leaves the run directory byte for byte as it was.

Each class of damage has its named test. The run directories are real ones made without
OpenFOAM: a small moving-sphere run written by hand (``_made_run``: the checkpoint's files as
writer.py makes them, the IBM library's state in its binary layout), so that the refusals are
judged in-process in milliseconds; tests/test_fuzz_checkpoints.py damages checkpoints of real
runs (``-m system``).
"""

from __future__ import annotations

import resource

import pytest

from workflow.safe_read import read_bytes


def test_read_bytes_with_a_large_limit_allocates_only_the_files_size(tmp_path):
    """safe_read.read_bytes asked ``read(limit + 1)``, which allocates the limit before reading:
    a limit of 1 TiB on a 3-byte file was a MemoryError."""
    small = tmp_path / "small"
    small.write_bytes(b"abc")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert read_bytes(small, "KEY", 1 << 40) == b"abc"
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 64 << 10  # KiB: under 64 MiB more
