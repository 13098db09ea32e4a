"""The probe stage: labels that match the env, a cache that serves them, heads that read a
label out of features that hold it and stay at chance on features that do not, and the
command with a trained run, a pretrained encoder without weights, resume and the report."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from geopeg.envs.config import EnvConfig
from geopeg.errors import GeopegError
from geopeg.policies import ENCODERS, Encoder, compute_stats, make_policy
from geopeg.probe import CLASS_LABELS, FACTOR_LABELS, LabelledSet, ProbeConfig, run_probe, runner
from geopeg.probe import labels as L
from geopeg.probe.metrics import composed_turn

TINY = {"num_train": 20, "num_test": 10, "steps": 2, "head_steps": 10, "hidden": 8,
        "image_size": 16, "shift_pad": 2, "width": 4, "progress": False}  # fmt: skip


def _tiny_env(**kw) -> EnvConfig:
    return EnvConfig(**{"variation": "XZTYZR", "image_size": 16, "views": ("top",),
                        "physics": "kinematic", **kw})  # fmt: skip


def test_labels_are_the_env_episode_and_the_cache_serves_them(tmp_path, monkeypatch):
    from geopeg.evaluate.rollout import make_env

    cfg = _tiny_env()
    got = L.load_split(cfg, "train", 6, tmp_path, log=lambda _: None)
    env = make_env(cfg)
    for i, seed in enumerate(got.seeds):
        obs, info = env.reset(seed=int(seed))
        np.testing.assert_array_equal(got.images["top"][i], obs["top"])
        assert got.labels["turn"][i] == info["relative_turn"]
        assert got.labels["peg_arm"][i] == ("left", "right").index(info["peg_arm"])
        n = 4 // info["symmetry_order"]
        for arm in ("left", "right"):
            assert got.labels[f"zr_{arm}"][i] == info["grasp"][arm]["zr"] % n
            assert got.labels[f"yr_{arm}"][i] == pytest.approx(info["grasp"][arm]["yr"])
    env.close()
    assert set(got.labels) == {*CLASS_LABELS, *FACTOR_LABELS, "order"}
    lab = got.labels  # the turn is the two arms' own turns composed
    np.testing.assert_array_equal(composed_turn(lab["zr_left"], lab["zr_right"], lab["order"]),
                                  lab["turn"])  # fmt: skip
    test = L.load_split(cfg, "test", 3, tmp_path, log=lambda _: None)
    assert not set(test.seeds) & set(got.seeds)

    def no_draw(*a, **k):
        raise AssertionError("drew resets although they were cached")

    monkeypatch.setattr(L, "draw_resets", no_draw)
    again = L.load_split(cfg, "train", 6, tmp_path, log=lambda _: None)
    np.testing.assert_array_equal(again.images["top"], got.images["top"])
    monkeypatch.undo()
    drawn = []
    real = L.draw_resets
    monkeypatch.setattr(L, "draw_resets", lambda c, s: drawn.append(c.views) or real(c, s))
    both = L.load_split(_tiny_env(views=("top", "left_wrist")), "train", 6, tmp_path,
                        log=lambda _: None)  # fmt: skip
    assert drawn == [("left_wrist",)]  # only the view not cached yet
    np.testing.assert_array_equal(both.labels["turn"], got.labels["turn"])


def _synthetic(n: int, seed: int, encode: bool) -> LabelledSet:
    """Resets with random labels; the top image's first row holds the turn one-hot in pixels
    0-3 and xt_left in pixel 4 when ``encode``, noise otherwise."""
    rng = np.random.default_rng(seed)
    order = rng.choice([1, 2, 4], n)
    k = 4 // order
    zl, zr = rng.integers(0, 4, n) % k, rng.integers(0, 4, n) % k
    labels = {"order": order, "turn": (zl + zr) % k, "zr_left": zl, "zr_right": zr,
              "peg_arm": rng.integers(0, 2, n)}  # fmt: skip
    for f in FACTOR_LABELS:  # only xt_left varies (the others get no head: a faster test)
        labels[f] = rng.uniform(-0.01, 0.01, n) if f == "xt_left" else np.zeros(n)
    img = rng.integers(0, 256, (n, 8, 8, 3), dtype=np.uint8)
    if encode:
        img[:, 0, :4] = 0
        img[np.arange(n), 0, labels["turn"]] = 255
        img[:, 0, 4] = np.round((labels["xt_left"] + 0.01) / 0.02 * 255).astype(np.uint8)[:, None]
    return LabelledSet({"top": img}, labels, np.array(["s"] * n), np.arange(n))


class _FirstRow(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, 0, 0, :5]  # (N, 5): the pixels the synthetic images write labels into


@pytest.mark.parametrize("encode", [True, False])
def test_probes_read_an_encoded_label_and_stay_at_chance_without_one(tmp_path, monkeypatch,
                                                                      encode):  # fmt: skip
    build = lambda frozen, weights, image_size, load_weights, **_: Encoder("fake", _FirstRow(), 5)  # noqa: E731
    monkeypatch.setitem(ENCODERS, "fake", (build, False))
    sets = {"train": _synthetic(1000, 0, encode), "test": _synthetic(800, 1, encode)}
    monkeypatch.setattr(runner, "load_split", lambda env, split, *a: sets[split])
    cfg = ProbeConfig(out=tmp_path / "p", encoder="fake", views=("top",), image_size=8,
                      num_train=1000, num_test=800, shift_pad=0, steps=150, batch_size=64,
                      lr=1e-2, hidden=32, head_steps=150, progress=False)  # fmt: skip
    summary = run_probe(cfg)
    rows = {(r["probe"], r["head"]): r["scores"] for r in summary["rows"]}
    assert set(rows) == {("frozen", "linear"), ("frozen", "mlp"), ("trainable", "linear"),
                         ("trainable", "mlp"), ("trainable", "its own mlp (end to end)")}  # fmt: skip
    majority = summary["chance"]["majority"]
    for key, s in rows.items():
        if encode:
            assert s["turn"]["accuracy"] > 0.98, key
            assert s["turn"]["accuracy_nonzero"] > 0.98, key
            assert s["xt_left"]["r2"] > 0.9, key
        else:
            assert abs(s["turn"]["accuracy"] - majority["turn"]["accuracy"]) < 0.05, key
            assert s["xt_left"]["r2"] < 0.05, key
        # zr_left is independent of what the images hold: chance either way
        assert abs(s["zr_left"]["accuracy"] - majority["zr_left"]["accuracy"]) < 0.05, key
        assert abs(s["peg_arm"]["accuracy"] - 0.5) < 0.06, key
    assert (tmp_path / "p" / "probe.md").read_text().count("\n|") >= 5


def _tiny_run(tmp_path):
    """A run folder with a (barely trained) BC-MLP on the top view at 16 px."""
    from geopeg.data.layout import make_env_args

    run = tmp_path / "run"
    policy = make_policy(encoder="resnet18-slim", encoder_width=4, image_size=16, hidden=(8,),
        shift_pad=2,
                         views=("top",), load_weights=False)  # fmt: skip
    prop = np.tile(np.r_[0.1, 0.0, 0.4, 1, 0, 0, 0, 1, 0], 2) + np.random.default_rng(0).normal(
        0, 0.01, (16, 18)
    )
    policy.set_normalization(compute_stats(prop, prop, "absolute"))
    policy.save_pretrained(run / "checkpoints" / "last")
    env = _tiny_env(variation="ZR")
    (run / "env_args.json").write_text(json.dumps(make_env_args(env.to_dict())))
    return run, policy


def test_run_probe_reads_the_policys_own_features(tmp_path):
    from geopeg.probe.features import image_features

    run, policy = _tiny_run(tmp_path)
    cfg = ProbeConfig(out=tmp_path / "p", run=run, cache=tmp_path / "c",
                      **{k: v for k, v in TINY.items() if k not in ("image_size", "width")})  # fmt: skip
    summary = run_probe(cfg)
    assert [(r["probe"], r["head"]) for r in summary["rows"]] == [("run", "linear"), ("run", "mlp")]
    assert summary["settings"]["views"] == ["top"] and summary["settings"]["variation"] == "ZR"
    assert summary["rows"][0]["feature_dim"] == policy.feat_dim - 18
    from geopeg.probe.tables import probe_table, run_name

    assert probe_table(summary)[1][0][0].startswith(f"bc-mlp run ({tmp_path.name})'s ")
    cell = {"settings": {"run": {"checkpoint": "runs/g1/cells/bc-mlp__x/run/checkpoints/last"}}}
    assert run_name(cell) == "g1" and run_name({"settings": {}}) is None
    img = {"top": torch.randint(0, 256, (2, 16, 16, 3), dtype=torch.uint8)}
    full = policy.features({**img, "proprio": torch.zeros(2, 18)})[:, -1]
    torch.testing.assert_close(image_features(policy, img), full[:, :-18])
    with pytest.raises(GeopegError, match="differs from the run's"):
        run_probe(ProbeConfig(out=tmp_path / "q", run=run, views=("left_wrist",), **TINY))


def test_command_writes_the_folder_resumes_and_refuses_other_settings(tmp_path, capsys):
    from geopeg.cli import main

    out, cache = tmp_path / "p", tmp_path / "c"
    args = ["probe", "--out", str(out), "--cache", str(cache), "--views", "top",
            "--num-train", "20", "--num-test", "10", "--steps", "2", "--head-steps", "10",
            "--image-size", "16", "--shift-pad", "2", "--width", "4", "--hidden", "8"]  # fmt: skip
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "| resnet18-slim w4 (random init), frozen, linear |" in printed
    assert "| resnet18-slim w4, trained on the labels (shift 2 px), linear |" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == runner.SUMMARY_KIND and summary["counts"]["test"] == 10
    assert all(
        r["computed"]["git_commit"] and r["computed"]["created_utc"] for r in summary["rows"]
    )
    assert {"frozen.json", "trainable.json"} == {p.name for p in (out / "probes").iterdir()}
    assert main(args) == 0
    assert "probe: frozen: kept from" in capsys.readouterr().out
    assert main([*args[:-2], "--hidden", "16"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("geopeg probe: error:") and "hidden" in err and "\n" not in err
    # Trainable-only flags: another --steps keeps the frozen rows and refuses the trainable's.
    more = [a if a != "2" or args[i - 1] != "--steps" else "3" for i, a in enumerate(args)]
    assert main([*more, "--probes", "frozen"]) == 0
    assert "probe: frozen: kept from" in capsys.readouterr().out
    assert main(more) == 2
    assert "holds a trainable probe with different steps" in capsys.readouterr().err
    (out / "probes" / "trainable.json").unlink()  # gone: that --steps trains it afresh
    assert main(more) == 0
    rows = json.loads((out / "probes" / "trainable.json").read_text())
    assert rows[0]["steps"] == 3 and rows[0]["trainable_key"]["steps"] == 3


def test_pretrained_encoder_without_weights_is_a_row_saying_so(tmp_path, no_weight_caches, capsys):
    cfg = ProbeConfig(out=tmp_path / "p", cache=tmp_path / "c", encoder="imagenet-resnet50",
                      views=("top",), **{k: v for k, v in TINY.items() if k != "width"})  # fmt: skip
    summary = run_probe(dataclass_replace(cfg, progress=True))
    assert [r["status"] for r in summary["rows"]] == ["weights not available"] * 2
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "weights not available" in ln]
    assert len(lines) == 2 and "no pretrained weights" in lines[0]
    with pytest.raises(GeopegError, match="does not exist"):  # a named file must be there
        run_probe(dataclass_replace(cfg, out=tmp_path / "q", encoder_weights=str(tmp_path / "x")))


def dataclass_replace(cfg, **kw):
    import dataclasses

    return dataclasses.replace(cfg, **kw)


@pytest.mark.parametrize(
    ("fields", "match"),
    [({"num_train": 0}, "--num-train 0 is out of range; give an integer >= 10"),
     ({"probes": ("frozen", "bogus")}, "bad --probes"),
     ({"probes": ("run",)}, "needs --run"),
     ({"lr": float("nan")}, "--lr nan is not a finite number"),
     ({"heads": ("cubic",)}, "bad --heads")],
)  # fmt: skip
def test_bad_settings_are_one_line_errors(tmp_path, fields, match):
    with pytest.raises(GeopegError, match=match) as err:
        run_probe(ProbeConfig(out=tmp_path / "p", **fields))
    assert "\n" not in str(err.value) and not (tmp_path / "p").exists()


def test_benchmark_section_times_a_whole_probe(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: benchmarks/
    from benchmarks.__main__ import BenchConfig, run

    result = run(BenchConfig(quick=True, only="probe", json=tmp_path / "b.json"))
    (sec,) = result["sections"]
    assert sec["section"] == "probe" and sec["ratios"][0]["target"] == "<= 1x"
    whole = sec["measures"][0]
    assert whole["name"].startswith("geopeg probe, 32 px") and whole["median"] > 0
    parts = sum(m["median"] for m in sec["measures"][2:])  # after the whole and its CPU
    assert parts == pytest.approx(whole["median"], rel=0.5)  # the parts make up the whole


def test_scene_split_holds_out_turn_pairs_whose_shape_and_arm_were_seen():
    def scenes(n: int, seed: int) -> LabelledSet:
        s = _synthetic(n, seed, encode=False)
        names = np.array(["o1", "o2", "o4"])[np.searchsorted([1, 2, 4], s.labels["order"])]
        return L.LabelledSet(s.images, s.labels, names, s.seeds)

    train, test = L.hold_out_scenes(scenes(800, 0), scenes(800, 1))
    tr, te = set(L.scene_keys(train)), set(L.scene_keys(test))
    assert te and not tr & te  # no held-out scene in training
    assert {k[:2] for k in te} <= {k[:2] for k in tr}  # its shape and arm were
    assert all(k[0] != "o4" for k in te)  # an order-4 shape has one pair: never held out
    per = {}
    for shape, arm, *_ in te:
        per.setdefault((shape, arm), set())
    held = {(s, a): {k[2:] for k in te if k[:2] == (s, a)} for s, a in per}
    assert all(len(v) == (4 if s == "o1" else 1) for (s, _), v in held.items())  # 1/4 of 16, 4
    np.testing.assert_array_equal(test.frames("top", np.arange(3)),
                                  test.images["top"][test.rows[:3]])  # fmt: skip


def _probe_folders(tmp_path, monkeypatch) -> list:
    """Two probe folders (top at 8 and 16 px) from synthetic resets and the fake encoder."""
    build = lambda frozen, weights, image_size, load_weights, **_: Encoder("fake", _FirstRow(), 5)  # noqa: E731
    monkeypatch.setitem(ENCODERS, "fake", (build, False))
    sets = {"train": _synthetic(200, 0, True), "test": _synthetic(100, 1, True)}
    monkeypatch.setattr(runner, "load_split", lambda env, split, *a: sets[split])
    out = []
    for size in (8, 16):
        cfg = ProbeConfig(out=tmp_path / "probes" / f"s{size}", encoder="fake", views=("top",),
                          image_size=size, num_train=200, num_test=100, shift_pad=0, steps=5,
                          hidden=8, head_steps=20, probes=("frozen",), progress=False)  # fmt: skip
        run_probe(cfg)
        out.append(cfg.out)
    return out


def test_report_renders_probe_folders_with_the_summary_numbers(tmp_path, monkeypatch):
    from geopeg.probe.tables import probe_table
    from geopeg.report import results_report
    from report_factory import make_eval, parse_html, table_rows

    folders = _probe_folders(tmp_path, monkeypatch)
    md = results_report([tmp_path / "probes"], tmp_path / "rep", html=True)
    assert md.name == "report.md" and md.read_text().startswith("# Representation probes")
    doc = parse_html((tmp_path / "rep" / "report.html").read_text())
    for k, folder in enumerate(sorted(folders, key=str)):  # the page keeps path order
        summary = json.loads((folder / "summary.json").read_text())
        header, rows = probe_table(summary)
        assert table_rows(doc.by_id(f"probe-{k}")) == {r[0]: r[1:] for r in rows}
    overview = table_rows(doc.by_id("overview-turn-accuracy_nonzero"))
    assert list(overview)[-2:] == ["chance: majority class / mean",
                                   "chance: shape known, turn guessed"]  # fmt: skip
    assert len(overview["fake (random init), frozen, linear"]) == 2  # one column per folder
    # Beside an evaluation: the eval report as before, the probes on their own page.
    make_eval(tmp_path / "evals" / "eval")
    md = results_report([tmp_path / "evals", tmp_path / "probes"], tmp_path / "both", html=True)
    assert "Representation probes" not in md.read_text()
    assert (tmp_path / "both" / "probes.html").is_file()
    assert (tmp_path / "both" / "report.html").is_file()
