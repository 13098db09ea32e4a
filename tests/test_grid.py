"""Benchmark grid: registry, a tiny end-to-end grid (collect -> train -> eval -> report), resume,
and a tiny policy x encoder grid (every registered policy's cells, report rows per policy)."""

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
        cell = cell_dir(tmp_path, "bc-mlp", "resnet18-slim", v, 3)
        done = json.loads((cell / "DONE.json").read_text())
        summary = json.loads((cell / "eval" / "summary.json").read_text())
        episodes = read_jsonl(cell / "eval" / "episodes.jsonl")
        assert done["variation"] == v and summary["success"]["successes"] == sum(
            e.success for e in episodes
        )
        assert (
            done["success_mean"]
            == summary["success"]["mean"]
            == pytest.approx(sum(e.success for e in episodes) / len(episodes))
        )
        assert summary["episodes"] == 2 and summary["label"]["num_demos"] == 3
        assert (cell / "run" / "checkpoints" / "last" / "model.safetensors").exists()
        assert len((cell / "eval" / "episodes.jsonl").read_text().splitlines()) == 2
    md = (tmp_path / "report" / "single_3.md").read_text()
    assert md.splitlines()[0] == "| Model | XT | ZR |" and "ResNet-18 (slim)" in md
    assert report.name == "report.md" and (tmp_path / "report" / "single_3.tex").exists()

    # The trained policy, evaluated again with the same seeds, gives identical episodes.
    cell = cell_dir(tmp_path, "bc-mlp", "resnet18-slim", "ZR", 3)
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
    monkeypatch.setattr("geopeg.data.collect.collect_dataset", boom)
    capsys.readouterr()
    run_grid(spec, tmp_path)
    assert "2/2 cells done, 0 to run" in capsys.readouterr().err

    # Other settings in the same folder are refused (cells would mix).
    with pytest.raises(
        GeopegError,
        match="--train-steps 4 saved, 5 requested.; pass the saved value .--train-steps 4. or give another --out",
    ):
        run_grid(make_grid("tiny", train_steps=5), tmp_path)

    # A cell whose marker is lost re-runs only what is missing: no training, eval resumes.
    zr = cell_dir(tmp_path, "bc-mlp", "resnet18-slim", "ZR", 3)
    before = (zr / "eval" / "episodes.jsonl").read_text()
    (zr / "DONE.json").unlink()
    run_grid(spec, tmp_path)
    assert (zr / "DONE.json").exists() and (zr / "eval" / "episodes.jsonl").read_text() == before
    # ... and its train time is still the training's, kept by the checkpoint, not this call's.
    trained = json.loads((zr / "run/checkpoints/last/trainer.json").read_text())["train_seconds"]
    assert trained > 0 and json.loads((zr / "DONE.json").read_text())["train_seconds"] == round(
        trained, 1
    )

    # Publishing copies the done cells' logs and tables, no data or weights; a cell not done
    # (marker gone) is left out, and publishing again drops what it no longer holds.
    pub = tmp_path / "pub"
    main(["--grid", "tiny", "--out", str(tmp_path), "--publish", str(pub)])
    assert (pub / "cells" / zr.name / "eval" / "summary.json").read_bytes() == (
        zr / "eval" / "summary.json"
    ).read_bytes()
    assert not list(pub.rglob("*.hdf5")) and not list(pub.rglob("*.safetensors"))
    rows = (pub / "cells.csv").read_text().splitlines()
    assert rows[0].startswith("cell,success,steps x batch,train min") and len(rows) == 3
    assert "bc-mlp__resnet18-slim__ZR__3" in (pub / "cells.md").read_text()
    assert "4 x 4" in rows[1]  # the tiny grid's steps x batch, read from the run's config
    machine = json.loads((pub / "machine.json").read_text())[0]
    assert machine["cores"] >= 1 and machine["model"] in rows[1]  # the CPU of each cell
    assert (pub / "report" / "single_3.md").exists() and (pub / "grid.json").exists()
    (zr / "DONE.json").unlink()
    main(["--grid", "tiny", "--out", str(tmp_path), "--publish", str(pub)])
    assert not (pub / "cells" / zr.name).exists() and len(
        (pub / "cells.csv").read_text().splitlines()) == 2  # fmt: skip
    with pytest.raises(GeopegError, match="no grid"):
        main(["--grid", "tiny", "--out", str(tmp_path / "nothing"), "--publish", str(pub)])


def test_failed_cell_is_reported_and_others_finish(tmp_path, monkeypatch):
    # Two cells of one dataset (one collection; the whole pipeline's own test is above), the
    # BC-RNN one crashing: the BC-MLP cell still trains, evaluates and is reported.
    spec = make_grid("tiny", variations=("XT",), policies=("bc-mlp", "bc-rnn"), train_steps=2,
                     eval_episodes=1, max_steps=4, compare_paper=None)  # fmt: skip
    real = grid_mod.cell_stage

    def flaky(spec, out, p, e, v, n, dataset, threads=None):
        if p == "bc-rnn":
            raise RuntimeError("simulated crash")
        return real(spec, out, p, e, v, n, dataset, threads)

    monkeypatch.setattr(grid_mod, "cell_stage", flaky)
    with pytest.raises(GeopegError, match=r"1 cell\(s\) failed .*bc-rnn.*simulated crash"):
        run_grid(spec, tmp_path)
    assert (cell_dir(tmp_path, "bc-mlp", "resnet18-slim", "XT", 3) / "DONE.json").exists()
    assert not (cell_dir(tmp_path, "bc-rnn", "resnet18-slim", "XT", 3) / "DONE.json").exists()
    assert (tmp_path / "report" / "single_3.md").exists()


def test_cli_dry_run_lists_cells(tmp_path, capsys):
    assert main(["--grid", "paper-table2", "--out", str(tmp_path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 32 and all(x.startswith("todo") for x in lines)
    assert any("clip-vit-b16" in x and "XZTYZR" in x and "1000" in x for x in lines)
    assert all(x.split()[1] == "bc-mlp" for x in lines)


def test_policy_axis_and_per_policy_presets(tmp_path):
    from geopeg.pipeline.cells import train_config

    spec = make_grid("cpu-policies")
    assert len(spec.cells()) == 6 and {c[0] for c in spec.cells()} == {"bc-mlp", "diffusion", "act"}
    cfgs = {p: train_config(spec, p, "resnet18-slim", "d.hdf5", tmp_path, None)
            for p in spec.policies}  # fmt: skip
    assert (cfgs["diffusion"].preset, cfgs["diffusion"].model.policy) == (
        "diffusion-cpu",
        "diffusion",
    )
    assert cfgs["act"].model.chunk_size == 20 and cfgs["bc-mlp"].preset == "cpu"
    assert cfgs["diffusion"].steps != cfgs["bc-mlp"].steps  # None: each preset's own steps
    dirs = {cell_dir(tmp_path, *c) for c in spec.cells()}
    assert len(dirs) == 6  # one folder per policy, even on one encoder


def test_cpu_turns_grid_uses_the_papers_demo_counts(tmp_path):
    spec = make_grid("cpu-turns")
    assert spec.datasets() == [("ZR", 100), ("XTZR", 1000), ("YRZR", 1000), ("XZTYZR", 1000)]
    assert len(spec.cells()) == 12 and spec.cells()[0] == ("bc-mlp", "resnet18-slim", "ZR", 100)
    assert (spec.physics, spec.image_size, spec.eval_seeds) == ("kinematic", 84, (0, 100, 200))
    assert make_grid("cpu-turns-contact").physics == "contact"
    assert make_grid("cpu-turns-contact").cells() == spec.cells()
    assert len({cell_dir(tmp_path, *c) for c in spec.cells()}) == 12
    # Without variation_demos every variation gets every count, as before.
    assert make_grid("demos-sweep").datasets()[:2] == [("XTZR", 100), ("ZTZR", 100)]


@pytest.mark.slow  # a whole pipeline: the default run keeps one (test_grid.py's tiny grid)
def test_tiny_policy_by_encoder_grid_end_to_end(tmp_path):
    # Every registered policy but the BC ones already in the grid test above, on two encoders.
    spec = make_grid("tiny", policies=("diffusion", "act"), variations=("XT",),
                     encoders=("resnet18-slim", "resnet18"), train_steps=2, max_steps=4,
                     eval_episodes=1, compare_paper=None)  # fmt: skip
    run_grid(spec, tmp_path)
    for p, e, v, n in spec.cells():
        done = json.loads((cell_dir(tmp_path, p, e, v, n) / "DONE.json").read_text())
        assert done["policy"] == p and done["encoder"] == e
        summary = json.loads((cell_dir(tmp_path, p, e, v, n) / "eval" / "summary.json").read_text())
        assert summary["label"]["policy"] == p and summary["label"]["preset"] == f"{p}-cpu"
    md = (tmp_path / "report" / "single_3.md").read_text()
    for row in ("ResNet-18 (slim), Diffusion Policy", "ResNet-18, ACT"):
        assert row in md, md


@pytest.mark.slow
def test_tiny_grid_on_ray(tmp_path):
    run_grid(make_grid("tiny"), tmp_path, workers=2)
    assert (cell_dir(tmp_path, "bc-mlp", "resnet18-slim", "ZR", 3) / "DONE.json").exists()


def test_grid_folder_from_before_a_new_field_still_resumes(tmp_path):
    """A grid.json written before GridSpec grew a field (here variation_demos) holds that
    field's default: the same grid resumes; other settings are still refused."""
    from geopeg.provenance import save_config

    spec = make_grid("tiny")
    save_config(spec, tmp_path / "grid.json")
    doc = json.loads((tmp_path / "grid.json").read_text())
    del doc["config"]["variation_demos"]
    (tmp_path / "grid.json").write_text(json.dumps(doc))
    grid_mod._check_same_grid(spec, tmp_path / "grid.json")  # no error
    with pytest.raises(
        GeopegError, match="grid field variation_demos.ZR None saved, .5. requested"
    ):
        grid_mod._check_same_grid(make_grid("tiny", variation_demos={"ZR": (5,)}),
                                  tmp_path / "grid.json")  # fmt: skip


def test_ray_grid_submits_datasets_and_cells_in_grid_order(tmp_path, monkeypatch):
    """Ray starts ready tasks roughly in submission order: the smallest dataset (and so its
    cells) must be submitted first, in the grid's order, not in a set's."""
    import contextlib

    submitted = []

    class FakeRay:
        def remote(self, **_):
            def wrap(fn):
                class Task:
                    @staticmethod
                    def remote(*args):
                        submitted.append((fn.__name__, args[2:]))
                        return len(submitted)

                return Task

            return wrap

        def wait(self, pending, num_returns):
            return pending[:1], pending[1:]

        def get(self, ref):
            return ref

    monkeypatch.setattr("geopeg.parallel.ray_pool", lambda *a: contextlib.nullcontext(FakeRay()))
    spec = make_grid("cpu-turns")
    todo = spec.cells()
    assert grid_mod._run_ray(spec, tmp_path, todo, 2, None, 0) == []
    collects = [args[:2] for name, args in submitted if name == "collect_stage"]
    assert collects == [("ZR", 100), ("XTZR", 1000), ("YRZR", 1000), ("XZTYZR", 1000)]
    cells = [args[:4] for name, args in submitted if name == "cell_stage"]
    assert cells == todo


def test_published_commit_keeps_the_dirty_mark():
    from geopeg.pipeline.publish import _short_commit

    assert _short_commit("4f8fc4bc1dccf70cd681a59eaa1b765cc403e936+dirty") == "4f8fc4bc1dcc+dirty"
    assert _short_commit("4f8fc4bc1dccf70cd681a59eaa1b765cc403e936") == "4f8fc4bc1dcc"
    assert _short_commit("") == ""


@pytest.mark.slow  # a whole pipeline: the default run keeps one (test_grid.py's tiny grid)
def test_learning_curve_grid_evaluates_snapshots_of_one_run(tmp_path):
    """curve_steps: the cell's run keeps snapshots, each is evaluated into curves/<cell>/,
    with its training budget in the label; DONE.json lists the points; publish copies them."""
    from geopeg.pipeline.cells import curve_dir
    from geopeg.pipeline.publish import publish_grid

    spec = make_grid("tiny", variations=("ZR",), train_steps=6, curve_steps=(2, 4))
    run_grid(spec, tmp_path)
    cell = ("bc-mlp", "resnet18-slim", "ZR", 3)
    done = json.loads((cell_dir(tmp_path, *cell) / "DONE.json").read_text())
    assert [p["step"] for p in done["curve"]] == [2, 4]
    assert [p["samples"] for p in done["curve"]] == [8, 16]  # steps x batch 4
    for point in done["curve"]:
        summary = json.loads(open(point["summary"]).read())
        assert summary["label"]["checkpoint"] == f"step_{point['step']}"
        assert summary["episodes"] == 2 and point["success_mean"] == summary["success"]["mean"]
    last = json.loads((cell_dir(tmp_path, *cell) / "eval" / "summary.json").read_text())
    assert last["label"]["train_step"] == 6 and last["label"]["train_samples"] == 24
    assert not (tmp_path / "report" / "curves").exists()  # the cells' report holds no curve
    publish_grid(spec, tmp_path, tmp_path / "pub")
    names = sorted(
        p.name for p in (tmp_path / "pub" / "curves" / curve_dir(tmp_path, *cell).name).iterdir()
    )
    assert names == ["step_2", "step_4"]
    # the curve's table and plot, in the grid's report and the published one
    from geopeg.report.curves import load_curves, paper_curve, paper_curve_path

    for where in (tmp_path, tmp_path / "pub"):
        points = load_curves(where)[curve_dir(tmp_path, *cell).name]
        assert [(p.step, p.samples) for p in points] == [(2, 8), (4, 16), (6, 24)]
        assert (where / "report" / "curve_ZR.png").stat().st_size > 5000
        md = (where / "report" / "curves.md").read_text()
        assert "bc-mlp / ZR x 3 @ 0k (2 steps)" in md and md.count("bc-mlp / ZR") == 3
    paper = paper_curve(paper_curve_path())
    assert paper["Order 4"][0] == (160_000, 0.025) and len(paper["Order 1"]) == 5


def test_attribution_grids_change_one_thing_each(tmp_path):
    """Each zr-<change> grid is the cpu-turns-zr-paper BC-MLP cell with only its change;
    a model override that is no policy field is refused in one line."""
    from pathlib import Path

    from geopeg.pipeline.cells import train_config
    from geopeg.pipeline.grids import ATTRIBUTION
    from geopeg.provenance import config_to_dict

    def flat(name):
        spec = make_grid(name)
        p, e, v, n = spec.cells()[0]
        cfg = config_to_dict(train_config(spec, p, e, "d.hdf5", Path("r"), None))
        model = cfg.pop("model")
        return {**cfg, **{f"model.{k}": x for k, x in model.items()}}

    base = flat("cpu-turns-zr-paper")
    for name in ATTRIBUTION:
        diff = {k for k, x in flat(f"zr-{name}").items() if base.get(k) != x}
        assert 1 <= len(diff) <= 2, (name, diff)  # resnet18 names its (unchanged) pooling
    with pytest.raises(GeopegError, match="model_overrides \\['pool'\\]"):
        spec = make_grid("tiny", model_overrides={"pool": "avg"})
        train_config(spec, "bc-mlp", "resnet18-slim", "d.hdf5", tmp_path, None)
