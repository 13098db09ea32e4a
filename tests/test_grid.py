"""Benchmark grid: registry, a tiny end-to-end grid (collect -> train -> eval -> report), resume."""

import json

import pytest

from geopeg.errors import GeopegError
from geopeg.evaluate import EvalConfig, read_jsonl, run_eval
from geopeg.pipeline import grid as grid_mod
from geopeg.pipeline.cells import cell_dir, data_dir
from geopeg.pipeline.grid import main, run_grid
from geopeg.pipeline.grids import GRIDS, PAPER_ENCODERS, make_grid


def test_named_grids():
    t1 = make_grid("paper-table1")
    assert len(t1.cells()) == 32 and set(t1.variations) == {"XT", "ZT", "YR", "ZR"}
    assert t1.num_demos == (100,) and t1.encoders == PAPER_ENCODERS
    assert len(t1.datasets()) == 4  # one dataset per variation, shared by the 8 encoders
    t2 = make_grid("paper-table2")
    assert t2.num_demos == (1000,) and t2.variations == ("XTZR", "ZTZR", "YRZR", "XZTYZR")
    assert make_grid("demos-sweep").num_demos == (100, 1000, 10_000)
    assert make_grid("tiny", train_steps=2).train_steps == 2
    with pytest.raises(GeopegError, match="paper-table1"):
        make_grid("paper-tabel1")
    with pytest.raises(GeopegError, match="unknown grid field"):
        make_grid("tiny", steps=2)
    assert set(GRIDS) >= {"paper-table1", "paper-table2", "demos-sweep", "tiny"}


def test_tiny_grid_end_to_end_and_resume(tmp_path, monkeypatch, capsys):
    spec = make_grid("tiny")
    report = run_grid(spec, tmp_path)
    for v in spec.variations:
        assert (data_dir(tmp_path, v, 3) / "DONE.json").exists()
        cell = cell_dir(tmp_path, "resnet18-slim", v, 3)
        done = json.loads((cell / "DONE.json").read_text())
        assert done["variation"] == v and 0.0 <= done["success_mean"] <= 1.0
        summary = json.loads((cell / "eval" / "summary.json").read_text())
        assert summary["episodes"] == 2 and summary["label"]["num_demos"] == 3
        assert (cell / "run" / "checkpoints" / "last" / "model.safetensors").exists()
        assert len((cell / "eval" / "episodes.jsonl").read_text().splitlines()) == 2
    md = (tmp_path / "report" / "single_3.md").read_text()
    assert md.splitlines()[0] == "| Model | XT | ZR |" and "ResNet-18 (slim)" in md
    assert report.name == "report.md" and (tmp_path / "report" / "single_3.tex").exists()

    # The trained policy, evaluated again with the same seeds, gives identical episodes.
    cell = cell_dir(tmp_path, "resnet18-slim", "ZR", 3)
    again = run_eval(EvalConfig(run=cell / "run", variation="ZR", episodes=2, seeds=(0,),
                                checkpoint="last", max_steps=8, out=tmp_path / "again"))  # fmt: skip
    assert read_jsonl(tmp_path / "again" / "episodes.jsonl") == read_jsonl(
        cell / "eval" / "episodes.jsonl"
    )
    first = json.loads((cell / "eval" / "summary.json").read_text())
    assert again["success"] == first["success"] and again["by_shape"] == first["by_shape"]

    # Re-run: every stage is skipped (training would now fail loudly if called).
    def boom(*a, **k):
        raise AssertionError("stage re-ran")

    monkeypatch.setattr("geopeg.train.train", boom)
    monkeypatch.setattr("geopeg.data.collect.collect", boom)
    capsys.readouterr()
    run_grid(spec, tmp_path)
    assert "2/2 cells done, 0 to run" in capsys.readouterr().err

    # Other settings in the same folder are refused (cells would mix).
    with pytest.raises(GeopegError, match="different train_steps"):
        run_grid(make_grid("tiny", train_steps=5), tmp_path)

    # A cell whose marker is lost re-runs only what is missing: no training, eval resumes.
    zr = cell_dir(tmp_path, "resnet18-slim", "ZR", 3)
    before = (zr / "eval" / "episodes.jsonl").read_text()
    (zr / "DONE.json").unlink()
    run_grid(spec, tmp_path)
    assert (zr / "DONE.json").exists() and (zr / "eval" / "episodes.jsonl").read_text() == before


def test_failed_cell_is_reported_and_others_finish(tmp_path, monkeypatch):
    spec = make_grid("tiny", variations=("XT", "ZR"))
    real = grid_mod.cell_stage

    def flaky(spec, out, e, v, n, dataset, threads=None):
        if v == "ZR":
            raise RuntimeError("simulated crash")
        return real(spec, out, e, v, n, dataset, threads)

    monkeypatch.setattr(grid_mod, "cell_stage", flaky)
    with pytest.raises(GeopegError, match=r"1 cell\(s\) failed .*ZR.*simulated crash"):
        run_grid(spec, tmp_path)
    assert (cell_dir(tmp_path, "resnet18-slim", "XT", 3) / "DONE.json").exists()
    assert (tmp_path / "report" / "single_3.md").exists()


def test_cli_dry_run_lists_cells(tmp_path, capsys):
    assert main(["--grid", "paper-table2", "--out", str(tmp_path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 32 and all(x.startswith("todo") for x in lines)
    assert any("clip-vit-b16" in x and "XZTYZR" in x and "1000" in x for x in lines)


@pytest.mark.slow
def test_tiny_grid_on_ray(tmp_path):
    run_grid(make_grid("tiny"), tmp_path, workers=2)
    assert (cell_dir(tmp_path, "resnet18-slim", "ZR", 3) / "DONE.json").exists()
