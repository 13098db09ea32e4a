"""HDF5's file lock is recognised by error type/errno, not by wording: a truncated file (whose
message says "sblock") fails at once, a file really held by another process waits, then says so."""

from __future__ import annotations

import errno
import shutil
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from fake_env import fake_collect_config
from geopeg.cli import main
from geopeg.data import collect_dataset, list_demos
from geopeg.data.locking import is_lock_error, open_dataset, open_locked
from geopeg.errors import GeopegError

_HOLD = """
import sys, time, h5py
f = h5py.File(sys.argv[1], "r+")
print("holding", flush=True)
time.sleep(30)
"""


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    out = tmp_path_factory.mktemp("lock") / "good.hdf5"
    collect_dataset(fake_collect_config(out, num_demos=3))
    return out


@pytest.fixture()
def truncated(good, tmp_path):
    bad = tmp_path / "trunc.hdf5"
    shutil.copy(good, bad)
    with open(bad, "r+b") as fh:
        fh.truncate(bad.stat().st_size // 2)
    return bad


def test_lock_errors_are_told_by_type_and_errno():
    assert is_lock_error(BlockingIOError(errno.EAGAIN, "unable to lock file"))
    assert is_lock_error(OSError(errno.EWOULDBLOCK, "whatever the wording"))
    # HDF5's truncation message: contains "lock" (in "sblock") but is no lock error
    trunc = OSError("Unable to synchronously open file (truncated file: eof = 1500, sblock->...)")
    assert not is_lock_error(trunc)
    assert not is_lock_error(OSError(errno.ENOENT, "no such file"))


def test_truncated_file_fails_at_once_without_blaming_another_process(truncated):
    t0 = time.monotonic()
    with pytest.raises(GeopegError) as err:
        open_dataset(truncated, "r+")
    assert time.monotonic() - t0 < 2.0  # the old substring test waited the full 10 s
    msg = str(err.value)
    assert "truncated" in msg and "another process" not in msg and "\n" not in msg


def test_verify_repair_on_a_truncated_file_is_quick_and_one_line(truncated, capsys):
    t0 = time.monotonic()
    rc = main(["data", "verify", "--repair", str(truncated)])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err.strip()
    assert rc != 0 and elapsed < 3.0, elapsed
    assert len(err.splitlines()) == 1 and "truncated" in err
    assert "another process" not in err and "data verify" not in err  # no circular advice


def test_a_file_held_by_another_process_waits_then_says_so(good, tmp_path):
    held = tmp_path / "held.hdf5"
    shutil.copy(good, held)
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(held)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "holding"
        t0 = time.monotonic()
        with pytest.raises(GeopegError, match="open in another process"):
            open_locked(held, "r+", wait_s=0.5)
        assert 0.5 <= time.monotonic() - t0 < 5.0  # it waited for the holder first
        assert len(list_demos(held)) == 3  # a reader still reads (locking off)
        with open_locked(held, "r") as f:
            assert isinstance(f, h5py.File) and np.asarray(f["data/demo_0/actions"]).shape[1] == 18
    finally:
        proc.kill()
        proc.wait()
