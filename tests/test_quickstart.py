"""`geopeg quickstart` at tiny size: every stage runs, writes its outputs, and a re-run resumes."""

import json

import numpy as np
import pytest

from geopeg.errors import GeopegError
from geopeg.pipeline import quickstart as qs


def _tiny(tmp_path, **kw):
    cfg = dict(
        out=tmp_path / "qs",
        num_demos=3,
        image_size=32,
        steps=4,
        episodes=2,
        seeds=(0,),
        workers=1,
        videos=1,
        progress=False,
    )
    cfg.update(kw)
    return qs.QuickstartConfig(**cfg)


@pytest.mark.slow  # a whole pipeline: the default run keeps one (test_grid.py's tiny grid)
def test_tiny_quickstart_end_to_end_then_resumes(tmp_path, capsys):
    cfg = _tiny(tmp_path)
    result = qs.run_quickstart(cfg)
    out = cfg.out
    episodes = [json.loads(line) for line in (out / "eval" / "episodes.jsonl").open()]
    assert result["episodes"] == len(episodes) == 2
    assert result["success"]["successes"] == sum(e["success"] for e in episodes)
    assert result["success"]["mean"] == pytest.approx(np.mean([e["success"] for e in episodes]))
    assert json.loads((out / "eval" / "summary.json").read_text())["success"] == result["success"]
    assert (out / "xt_3.hdf5").is_file()
    assert (out / "run" / "checkpoints" / "last" / "model.safetensors").is_file()
    trained = json.loads((out / "run" / "config.json").read_text())["config"]
    assert trained["preset"] == "cpu" and trained["steps"] == 4
    assert len((out / "eval" / "episodes.jsonl").read_text().splitlines()) == 2
    assert list((out / "eval" / "videos").glob("*.mp4")) or list(
        (out / "eval" / "videos").glob("*.gif")
    )
    assert (out / "report" / "report.md").is_file()
    assert json.loads((out / "quickstart.json").read_text())["config"]["num_demos"] == 3
    printed = capsys.readouterr().out
    assert "report:" in printed and "| Objects | XT |" in printed and "| all |" in printed

    # A second run finds every stage done: the dataset, run and episodes are reused as they are.
    ckpt = out / "run" / "checkpoints" / "last" / "model.safetensors"
    before = ckpt.stat().st_mtime_ns
    again = qs.run_quickstart(cfg)
    assert ckpt.stat().st_mtime_ns == before
    assert again["success"] == result["success"]

    # The same folder with other job settings is refused (resuming would mix two jobs).
    with pytest.raises(
        GeopegError,
        match="--num-demos 3 saved, 4 requested.; pass the saved value .--num-demos 3. or choose another --out",
    ):
        qs.run_quickstart(_tiny(tmp_path, num_demos=4))


def test_bad_quickstart_config_is_one_line(tmp_path):
    with pytest.raises(GeopegError, match="--num-demos"):
        qs.run_quickstart(_tiny(tmp_path, num_demos=1))
    with pytest.raises(GeopegError, match="variation"):
        qs.run_quickstart(_tiny(tmp_path, variation="XQ"))
