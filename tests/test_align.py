"""The alignment rule (``EnvConfig.align``): the paper's (each arm undoes its own grasp) and
geopeg's former relative rule (only the peg arm turns), as the task, the env, stored records,
resume and the report's turn split see them."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from geopeg import geometry as g
from geopeg.envs import task
from geopeg.envs.config import ENV_VERSION, EnvConfig, record_kwargs
from geopeg.errors import GeopegError
from geopeg.objects import SHAPES, ObjectSpec, make_shape
from geopeg.sim.layout import ARMS

SPEC = ObjectSpec()


def _grasp(rng: np.random.Generator, zr: int) -> dict[str, float | int]:
    xt, zt, yr = rng.uniform(-1, 1, 3) * (0.01, 0.01, math.radians(11.25))
    return {"xt": float(xt), "zt": float(zt), "yr": float(yr), "zr": int(zr)}


def _other(arm: str) -> str:
    return ARMS[1] if arm == ARMS[0] else ARMS[0]


@pytest.mark.parametrize("name", list(SHAPES))
def test_paper_rule_each_arms_target_depends_on_its_own_grasp_only(name):
    """Under the paper rule, redrawing one arm's grasp (offsets and turn) leaves the other
    arm's align and insert targets unchanged, and each object meets in one canonical world
    pose whatever its grasp. Under the relative rule the peg arm's target follows the hole's
    turn (the test would fail there)."""
    shape, rng = make_shape(name), np.random.default_rng(0)
    for peg_arm in ARMS:
        for trial in range(6):
            zr = rng.choice(shape.zr_turns, size=3)
            base = {peg_arm: _grasp(rng, zr[0]), _other(peg_arm): _grasp(rng, zr[1])}
            for moved in ARMS:
                changed = {**base, moved: _grasp(rng, zr[2])}
                for sep in (0.0, 0.15):
                    a = task.insert_targets(task.Episode(shape, peg_arm, base), SPEC, sep, "paper")
                    b = task.insert_targets(
                        task.Episode(shape, peg_arm, changed), SPEC, sep, "paper"
                    )
                    kept = _other(moved)
                    assert np.allclose(a[kept], b[kept], atol=1e-12), (peg_arm, trial, moved)
            # the objects' world poses at insert are the same for every grasp
            ep = task.Episode(shape, peg_arm, base)
            t = task.insert_targets(ep, SPEC, 0.0, "paper")
            ref = task.Episode(shape, peg_arm, {a: _grasp(rng, 0) | {"xt": 0.0} for a in ARMS})
            t_ref = task.insert_targets(ref, SPEC, 0.0, "paper")
            for arm in ARMS:
                obj, obj_ref = t[arm] @ ep.t_ee_obj(arm), t_ref[arm] @ ref.t_ee_obj(arm)
                assert np.allclose(obj, obj_ref, atol=1e-9), (name, arm)


def test_relative_rule_peg_target_follows_the_hole_turn():
    shape = make_shape("key")
    zero = {"xt": 0.0, "zt": 0.0, "yr": 0.0}
    eps = [task.Episode(shape, "left", {"left": zero | {"zr": 0}, "right": zero | {"zr": k}})
           for k in (0, 1)]  # fmt: skip
    rel = [task.insert_targets(ep, SPEC, 0.0, "relative")["left"] for ep in eps]
    pap = [task.insert_targets(ep, SPEC, 0.0, "paper")["left"] for ep in eps]
    assert not np.allclose(rel[0], rel[1]) and np.allclose(pap[0], pap[1])


@pytest.mark.parametrize("align", ["paper", "relative"])
def test_both_rules_insert_the_peg_and_agree_on_success(align):
    """Whatever the rule, the insert targets put the peg in the hole: the task's success
    criterion holds at separation 0 for every shape, peg arm and pair of turns."""
    rng = np.random.default_rng(1)
    for name, peg_arm in itertools.product(SHAPES, ARMS):
        shape = make_shape(name)
        for zp, zh in itertools.product(shape.zr_turns, repeat=2):
            grasp = {peg_arm: _grasp(rng, zp), _other(peg_arm): _grasp(rng, zh)}
            ep = task.Episode(shape, peg_arm, grasp)
            t = task.insert_targets(ep, SPEC, 0.0, align)
            res = task.evaluate(ep, SPEC, t[peg_arm] @ ep.t_ee_obj(peg_arm),
                                t[ep.hole_arm] @ ep.t_ee_obj(ep.hole_arm), "kinematic")  # fmt: skip
            assert res["is_success"] and res["trans_err"] < 1e-9, (name, peg_arm, zp, zh)


def test_arm_turns_match_the_targets_wrist_turns():
    """``task.arm_turns`` names exactly the arms whose insert target is turned about the
    approach axis away from the unturned grasp's target, under each rule."""
    for name, peg_arm, align in itertools.product(SHAPES, ARMS, ("paper", "relative")):
        shape = make_shape(name)
        zero = {"xt": 0.0, "zt": 0.0, "yr": 0.0}
        ref = task.insert_targets(
            task.Episode(shape, peg_arm, {a: zero | {"zr": 0} for a in ARMS}), SPEC, 0.0, align
        )
        for zp, zh in itertools.product(shape.zr_turns, repeat=2):
            grasp = {peg_arm: zero | {"zr": zp}, _other(peg_arm): zero | {"zr": zh}}
            ep = task.Episode(shape, peg_arm, grasp)
            t = task.insert_targets(ep, SPEC, 0.0, align)
            turns = task.arm_turns(ep, align)
            for arm in ARMS:
                turned = g.rotation_angle(ref[arm][:3, :3].T @ t[arm][:3, :3]) > 1e-6
                assert turned == (turns[arm] != 0), (name, peg_arm, align, zp, zh, arm)
            assert task.relative_turn(ep) == task.arm_turns(ep, "relative")[peg_arm]


def test_unknown_rule_is_one_line():
    with pytest.raises(GeopegError, match="unknown align 'canonical'; valid: paper, relative"):
        EnvConfig(align="canonical")
    ep = task.Episode(make_shape("key"), "left", {a: {"xt": 0, "zt": 0, "yr": 0, "zr": 0}
                                                  for a in ARMS})  # fmt: skip
    with pytest.raises(GeopegError, match="unknown align rule"):
        task.insert_targets(ep, SPEC, 0.0, "nope")


def test_records_of_env_v1_read_as_the_relative_rule():
    v1 = {"env_name": "geopeg/PegInHole-v1", "env_version": 1, "env_kwargs": {"variation": "ZR"}}
    assert EnvConfig.from_record(v1).align == "relative"
    v2 = {"env_version": ENV_VERSION, "env_kwargs": {"variation": "ZR"}}
    assert EnvConfig.from_record(v2).align == "paper"
    stated = {"env_version": 1, "env_kwargs": {"align": "paper"}}
    assert record_kwargs(stated)["align"] == "paper"  # a stated rule is never overwritten
    assert EnvConfig().to_dict()["align"] == "paper"


def test_env_info_records_rule_and_turns():
    from geopeg.envs.peg_in_hole import PegInHoleEnv

    for align in ("paper", "relative"):
        env = PegInHoleEnv(physics="kinematic", variation="ZR", image_size=16, views=("top",),
                           align=align)  # fmt: skip
        for seed in range(12):
            _, info = env.reset(seed=seed)
            ep = env.unwrapped.episode
            assert info["align"] == align and info["relative_turn"] == task.relative_turn(ep)
            assert info["arm_turns"] == task.arm_turns(ep, align)
            want = task.targets_vec18(task.insert_targets(ep, env.spec_obj, 0.0, align))
            assert np.allclose(info["insert_ee"], want)
        env.close()


def test_collect_resume_refuses_another_rule(tmp_path):
    from geopeg.data.collect import CollectConfig, collect_dataset

    out = tmp_path / "zr.hdf5"
    small = dict(variation="ZR", num_demos=1, out=out, image_size=16, views=("top",),
                 physics="kinematic", progress=False)  # fmt: skip
    collect_dataset(CollectConfig(**small, align="relative"))
    before = out.read_bytes()
    with pytest.raises(GeopegError, match="--align 'relative' saved, 'paper' requested"):
        collect_dataset(CollectConfig(**{**small, "num_demos": 2}, align="paper", resume=True))
    assert out.read_bytes() == before
    from geopeg.data import load_env_args

    assert load_env_args(out)["env_kwargs"]["align"] == "relative"


def test_collect_resumes_a_file_from_before_shape_lists_were_recorded(tmp_path):
    """A dataset whose env_args predate ``shapes`` is taken to have today's list, by the
    collect check and by the writer it opens (which once compared the raw record)."""
    import h5py

    from geopeg.data import load_env_args
    from geopeg.data.collect import CollectConfig, collect_dataset

    out = tmp_path / "zr.hdf5"
    small = dict(variation="ZR", num_demos=1, out=out, image_size=16, views=("top",),
                 physics="kinematic", progress=False)  # fmt: skip
    collect_dataset(CollectConfig(**small))
    with h5py.File(out, "r+") as f:
        record = json.loads(f["data"].attrs["env_args"])
        del record["shapes"]
        f["data"].attrs["env_args"] = json.dumps(record)
    collect_dataset(CollectConfig(**{**small, "num_demos": 2}, resume=True))
    with h5py.File(out, "r") as f:
        assert len([k for k in f["data"] if k.startswith("demo_")]) == 2
    assert "shapes" not in load_env_args(out)  # the record is not rewritten


def test_report_splits_paper_rule_evals_by_the_arms_that_turn(tmp_path):
    from geopeg.evaluate.results import EpisodeResult
    from geopeg.report.failures import (
        ARM_TURN_GROUPS,
        arm_turn_group,
        count_arm_turns,
        load_eval_counts,
    )

    def ep(i, zl, zr, success, align="paper", shape="key", order=1):
        grasp = {"left": {"zr": zl}, "right": {"zr": zr}}
        return EpisodeResult(0, i, i, shape, order, "left", grasp, success, 0.0, 0.0, 5,
                             align=align)  # fmt: skip

    eps = [ep(0, 0, 0, True), ep(1, 1, 0, False), ep(2, 1, 3, True), ep(3, 1, 1, False),
           ep(4, 1, 1, True, shape="minus", order=2)]  # fmt: skip
    groups = [arm_turn_group(e) for e in eps]
    assert groups == [ARM_TURN_GROUPS[i] for i in (0, 1, 2, 3, 2)]
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(e.to_dict()) + "\n" for e in eps))
    _, split, arm_split = load_eval_counts(tmp_path)
    assert split == {"no turn needed": (3, 3), "turn needed": (0, 2)}
    assert arm_split == dict(zip(ARM_TURN_GROUPS, [(1, 1), (0, 1), (2, 2), (0, 1)], strict=True))
    # relative-rule logs and logs from before the rule was recorded get no paper split
    assert count_arm_turns([ep(0, 1, 0, True, align="relative")]) is None
    assert count_arm_turns([ep(0, 1, 0, True, align=None)]) is None


def test_never_turn_baseline_wins_exactly_the_cancelling_draws(tmp_path):
    """The turns tables' baseline row: the draws of an eval as a never-turning policy ends
    them; it is added once per variation, after the learners' rows."""
    from geopeg.evaluate.results import EpisodeResult, summarize
    from geopeg.report.failures import never_turn
    from geopeg.report.results import NEVER_TURNS, failure_tables

    def ep(i, zl, zr, success):
        grasp = {"left": {"zr": zl}, "right": {"zr": zr}}
        return EpisodeResult(0, i, i, "key", 1, "left", grasp, success, 0.0, 0.1, 5)

    eps = [ep(0, 0, 0, False), ep(1, 1, 3, False), ep(2, 1, 0, True), ep(3, 2, 1, True)]
    assert [r.success for r in never_turn(eps)] == [True, True, False, False]
    for k in range(2):  # two learners on the same draws
        folder = tmp_path / f"m{k}"
        folder.mkdir()
        (folder / "episodes.jsonl").write_text("".join(json.dumps(e.to_dict()) + "\n" for e in eps))
        label = {"model": f"m{k}", "variation": "ZR", "num_demos": 100}
        (folder / "summary.json").write_text(json.dumps(summarize(eps, label=label)))
    table = failure_tables([tmp_path])["turns_100"]
    assert table.rows[-1] == f"{NEVER_TURNS} / ZR" and len(table.rows) == 3
    assert table.text(table.rows[-1], "success, no turn needed") == "2"
    assert table.text(table.rows[-1], "success, turn needed") == "0"


def test_a_new_shape_keeps_old_records_episodes(tmp_path, monkeypatch, capsys):
    """Adding a tenth shape to the registry changes what seed 0 draws for objects=("all",);
    a dataset records the list its episodes were drawn from, so reading it back (eval, the
    adapter path) pins that list and draws the same episodes, eval says so, and a collect
    --resume refuses to append demos of the new distribution."""
    from geopeg.data import load_env_args
    from geopeg.data.collect import CollectConfig, collect_dataset
    from geopeg.envs.config import shape_drift
    from geopeg.envs.peg_in_hole import PegInHoleEnv
    from geopeg.evaluate.run_folder import resolve_env_config
    from geopeg.objects import shapes as shape_registry

    small = dict(variation="ZR", image_size=16, views=("top",), physics="kinematic")
    out = tmp_path / "zr.hdf5"
    collect_dataset(CollectConfig(**small, num_demos=1, out=out, progress=False))
    record = load_env_args(out)
    assert record["shapes"] == list(SHAPES)

    def draws(cfg):
        env = PegInHoleEnv(cfg)
        got = [env.reset(seed=s)[1]["shape"] for s in range(8)]  # 8 draws: enough to differ
        env.close()
        return got

    before = draws(EnvConfig.from_record(record))
    monkeypatch.setitem(shape_registry.SHAPES, "square", shape_registry.SHAPES["diamond"])
    assert "square" in EnvConfig().shape_names()  # the registry has a tenth shape now
    assert draws(EnvConfig(**small)) != before  # today's "all": other episodes for the seeds
    assert "were drawn from" in shape_drift(record)
    pinned = EnvConfig.from_record(record)
    assert "square" not in pinned.shape_names() and draws(pinned) == before
    run = tmp_path / "run"  # a run trained on that file: eval pins the list and says so
    run.mkdir()
    (run / "env_args.json").write_text(json.dumps(record))
    capsys.readouterr()
    assert resolve_env_config(run, None, None).shape_names() == pinned.shape_names()
    assert "evaluating on the recorded list" in capsys.readouterr().err
    from geopeg.evaluate import EvalConfig
    from geopeg.evaluate.adapters import adapter_setup

    ev = EvalConfig(adapter="geopeg.evaluate.adapters:ExampleAdapter", env_from=out)
    assert adapter_setup(ev)[0].shape_names() == pinned.shape_names()  # the adapter path too
    assert "evaluating on the recorded list" in capsys.readouterr().err
    with pytest.raises(GeopegError, match="--shapes"):
        collect_dataset(CollectConfig(**small, num_demos=2, out=out, resume=True, progress=False))


def test_the_shape_list_of_all_is_pinned_to_the_env_version():
    """A shape added to (or removed from) the registry changes what every seed draws for
    objects=("all",): such a change must bump ENV_VERSION and add its list here."""
    lists = {2: ("arrow", "key", "u", "pentagon", "minus", "hexagon", "diamond", "plus", "circle")}
    assert EnvConfig().shape_names() == lists[ENV_VERSION], "bump ENV_VERSION: see envs/README.md"
