"""Crash safety and bad files: kill -9 mid-collection then verify + --resume; half-written
demos; truncated, corrupt and non-HDF5 files give one-line errors; no silent overwrite."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from fake_env import TESTS_DIR, fake_collect_config
from geopeg.cli import main
from geopeg.data import collect_dataset, list_demos, open_dataset, read_demo, verify_dataset
from geopeg.errors import GeopegError

SLOW_ENV = "fake_env:SlowFakeEnvConfig"


def _cli(out, n, *extra):
    return [
        sys.executable,
        "-m",
        "geopeg.cli",
        "collect",
        "--variation",
        "XZTYZR",
        "--num-demos",
        str(n),
        "--out",
        str(out),
        "--image-size",
        "32",
        "--no-progress",
        "--env-entry",
        "fake_env:FakePegEnv",
        "--env-config-entry",
        SLOW_ENV,
        *extra,
    ]


def _env():
    return {**os.environ, "PYTHONPATH": str(TESTS_DIR), "OMP_NUM_THREADS": "1"}


def _count(out) -> int:
    try:
        return len(list_demos(out))
    except GeopegError:
        return 0  # not created yet, or caught mid-write by this reader


def _kill_after(out, n, at_least: int, rng: random.Random) -> None:
    proc = subprocess.Popen(
        _cli(out, n, *(["--resume"] if out.exists() else [])),
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 60
    while _count(out) < at_least and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(rng.uniform(0, 0.3))  # land anywhere in an episode or a write
    assert proc.poll() is None, proc.stderr.read().decode()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()


def _check_after_kill(out) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "geopeg.cli", "data", "verify", str(out)],
        env=_env(),
        capture_output=True,
        text=True,
    )
    assert "Traceback" not in res.stderr
    problems = [ln for ln in res.stderr.splitlines() if "BAD" not in ln]
    # all that a kill may leave: a half-written demo, or totals/masks one demo behind
    assert res.returncode == 0 or all("--repair" in ln for ln in problems), res.stderr


def _seeds(out):
    with h5py.File(out) as f:
        return [int(f[f"data/{n}"].attrs["seed"]) for n in list_demos(out)]


def test_kill_9_then_verify_and_resume(tmp_path):
    out, n = tmp_path / "k.hdf5", 10
    _kill_after(out, n, at_least=3, rng=random.Random(0))
    _check_after_kill(out)
    kept = _count(out)
    assert 3 <= kept < n
    res = subprocess.run(_cli(out, n, "--resume"), env=_env(), capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert verify_dataset(out) == []
    assert _seeds(out) == list(range(n))  # no duplicates, no gaps: this env never fails
    clean = tmp_path / "clean.hdf5"
    collect_dataset(fake_collect_config(clean, num_demos=n, env_config_entry=SLOW_ENV))
    for name in list_demos(clean):
        a, b = read_demo(out, name), read_demo(clean, name)
        assert np.array_equal(a["actions"], b["actions"])
        assert np.array_equal(a["obs"]["top"], b["obs"]["top"])


def test_ctrl_c_leaves_a_clean_file(tmp_path):
    out, n = tmp_path / "c.hdf5", 1000  # far more than it can write before the interrupt
    # A terminal's Ctrl-C: SIGINT at its default in the child even where this test runs in
    # the background (a non-interactive shell's `&` jobs inherit SIGINT ignored).
    proc = subprocess.Popen(_cli(out, n), env=_env(), stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip
    deadline = time.time() + 60
    while _count(out) < 2 and time.time() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the collection ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    assert verify_dataset(out) == []  # nothing half-written, totals and masks up to date
    assert 2 <= _count(out) < n


@pytest.mark.slow
def test_repeated_random_kills_never_lose_completed_demos(tmp_path):
    out, n, rng = tmp_path / "r.hdf5", 40, random.Random(1)
    for _ in range(12):
        before = _count(out)
        _kill_after(out, n, at_least=before + 1, rng=rng)
        _check_after_kill(out)
        assert _count(out) >= before  # nothing completed was lost
    assert subprocess.run(_cli(out, n, "--resume"), env=_env()).returncode == 0
    assert verify_dataset(out) == [] and _seeds(out) == list(range(n))


@pytest.fixture()
def good(tmp_path):
    out = tmp_path / "good.hdf5"
    collect_dataset(fake_collect_config(out, num_demos=4))
    return out


def _one_line_cli_error(capsys, argv) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc != 0 and err and "Traceback" not in err
    return err


def test_truncated_file_is_a_one_line_error(good, tmp_path, capsys):
    bad = tmp_path / "trunc.hdf5"
    shutil.copy(good, bad)
    with open(bad, "r+b") as fh:
        fh.truncate(bad.stat().st_size // 2)
    with pytest.raises(GeopegError) as err:
        open_dataset(bad)
    assert "\n" not in str(err.value) and "truncated" in str(err.value)
    assert "\n" not in _one_line_cli_error(capsys, ["data", "info", str(bad)])
    lines = _one_line_cli_error(capsys, ["data", "verify", str(bad)]).splitlines()
    assert len(lines) == 2 and "BAD" in lines[-1]


def test_non_hdf5_and_missing_files(tmp_path, capsys):
    junk = tmp_path / "junk.hdf5"
    junk.write_bytes(b"this is not an HDF5 file" * 100)
    with pytest.raises(GeopegError, match="not HDF5"):
        list_demos(junk)
    assert "\n" not in _one_line_cli_error(capsys, ["data", "info", str(junk)])
    with pytest.raises(GeopegError, match="does not exist"):
        list_demos(tmp_path / "missing.hdf5")


def test_corrupt_chunk_is_found_by_verify(good, tmp_path, capsys):
    bad = tmp_path / "corrupt.hdf5"
    shutil.copy(good, bad)
    with h5py.File(bad) as f:
        offset = f["data/demo_2/obs/top"].id.get_chunk_info(3).byte_offset
    with open(bad, "r+b") as fh:
        fh.seek(offset + 10)
        fh.write(b"\xff\x00\xff\x00\xff\x00")
    problems = verify_dataset(bad)
    assert problems and all("\n" not in p for p in problems)
    assert any(p.startswith("demo_2: unreadable") for p in problems), problems
    with pytest.raises(GeopegError, match="corrupt"):
        read_demo(bad, "demo_2")
    assert read_demo(bad, "demo_1")["actions"].shape[1] == 18  # the rest stays readable
    _one_line_cli_error(capsys, ["data", "verify", str(bad)])


def test_half_written_demo_is_detected_and_dropped_on_resume(good):
    with h5py.File(good, "r+") as f:  # what a kill in the middle of a write leaves
        g = f["data"].create_group("demo_4")
        g.create_dataset("actions", data=np.zeros((5, 18), np.float32))
    problems = verify_dataset(good)
    assert len(problems) == 1 and "demo_4: half-written" in problems[0]
    assert list_demos(good) == [f"demo_{i}" for i in range(4)]
    copy = good.with_name("copy.hdf5")
    shutil.copy(good, copy)
    assert main(["data", "verify", "--repair", str(copy)]) == 0
    assert verify_dataset(copy) == [] and list_demos(copy) == list_demos(good)
    collect_dataset(fake_collect_config(good, num_demos=6, resume=True))
    assert verify_dataset(good) == [] and len(list_demos(good)) == 6


def test_refuses_to_overwrite_and_checks_settings_on_resume(good):
    with pytest.raises(GeopegError, match="--resume"):
        collect_dataset(fake_collect_config(good, num_demos=4))
    with pytest.raises(
        GeopegError, match="other settings .--variation 'XZTYZR' saved, 'ZR' requested"
    ):
        collect_dataset(fake_collect_config(good, num_demos=5, resume=True, variation="ZR"))
    assert len(list_demos(good)) == 4
    collect_dataset(fake_collect_config(good, num_demos=2, overwrite=True))
    assert len(list_demos(good)) == 2
    summary = collect_dataset(fake_collect_config(good, num_demos=2, resume=True))
    assert summary["new_demos"] == 0  # already complete: nothing redone
