"""The one resume rule (geopeg.resume): every difference named as its flag with the saved and
the requested value; the settings a stage declares free pass; ``train(cfg)`` from Python and
``geopeg train`` refuse the same conflicts, whatever flags were typed."""

from __future__ import annotations

import pytest

from dataset_factory import make_dataset
from fake_env import fake_collect_config
from geopeg.cli import main as geopeg_main
from geopeg.data import collect_dataset
from geopeg.errors import GeopegError
from geopeg.policies import BCMLPConfig
from geopeg.resume import Difference, differences, refuse_differences
from geopeg.train import TrainConfig, train


def test_differences_names_nested_leaves_and_skips_the_free_ones():
    have = {"seed": 0, "workers": 1, "expert": {"jitter": 0.01, "move_speed": 0.04}}
    want = {"seed": 0, "workers": 4, "expert": {"jitter": 0.02, "move_speed": 0.04}, "new": 1}
    assert differences(have, want) == [
        Difference("expert.jitter", 0.01, 0.02), Difference("new", None, 1),
        Difference("workers", 1, 4)]  # fmt: skip
    assert differences(have, have) == []
    assert differences(have, want, free={"workers", "new"}) == [("expert.jitter", 0.01, 0.02)]
    assert differences(have, want, free={"expert", "workers", "new"}) == []  # a block is free


def test_refusal_is_one_line_naming_each_flag_its_values_and_the_fix():
    saved = {"seed": 0, "turned45": True, "seeds": [0, 100], "env": {"name": "geopeg"}}
    want = {"seed": 5, "turned45": False, "seeds": [0], "env": {"name": "other"}}
    with pytest.raises(GeopegError) as err:
        refuse_differences("out/ holds a job with other settings", saved, want,
                           fix="choose another --out",
                           flag=lambda k: "env name" if k == "env.name" else f"--{k}")  # fmt: skip
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("out/ holds a job with other settings (")
    for part in ("env name 'geopeg' saved, 'other' requested", "--seed 0 saved, 5 requested",
                 "--seeds [0, 100] saved, [0] requested", "--turned45 True saved, False requested"):  # fmt: skip
        assert part in msg, msg
    # Only flags can pass a saved value: the env's name is not one.
    assert msg.endswith("; pass the saved values (--seed 0 --seeds 0 100 --turned45) or "
                        "choose another --out")  # fmt: skip
    refuse_differences("never raised", saved, {**saved}, fix="-")


def test_collect_names_env_and_collection_settings_together_and_lets_free_ones_differ(tmp_path):
    out = tmp_path / "d.hdf5"
    collect_dataset(fake_collect_config(out, num_demos=2))
    with pytest.raises(GeopegError) as err:
        collect_dataset(fake_collect_config(out, num_demos=3, resume=True, variation="ZR", seed=4))
    msg = str(err.value)
    assert "--variation 'XZTYZR' saved, 'ZR' requested" in msg and "--seed 0 saved, 4" in msg
    assert "pass the saved values (--variation XZTYZR --seed 0) or collect into a new --out" in msg
    # How many and how the work runs may change.
    free = collect_dataset(fake_collect_config(out, num_demos=3, resume=True, max_failures=50))
    assert free["demos"] == 3


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("resume")
    data = make_dataset(folder / "d.hdf5", num_demos=3, size=32)
    model = BCMLPConfig(encoder="resnet18-slim", encoder_width=4, hidden=(16,), image_size=32,
                        views=("top",))  # fmt: skip
    cfg = TrainConfig(data=data, out=folder / "run", model=model, steps=2, batch_size=4,
                      log_every=1, eval_every=2, checkpoint_every=2, threads=1, progress=False)  # fmt: skip
    return train(cfg), cfg


def test_python_and_the_command_line_refuse_the_same_conflicts(run, capsys):
    folder, cfg = run
    # From Python: the run's own config with two changes, or only the changes.
    full = TrainConfig(**{**cfg.__dict__, "resume": True, "lr": 0.1,
                          "model": BCMLPConfig(**{**cfg.model.__dict__, "encoder_width": 8})})  # fmt: skip
    only = TrainConfig(out=folder, resume=True, lr=0.1, model=BCMLPConfig(encoder_width=8))
    msgs = []
    for request in (full, only):
        with pytest.raises(GeopegError) as err:
            train(request)
        msgs.append(str(err.value))
    rc = geopeg_main(["train", "--out", str(folder), "--resume", "--lr", "0.1",
                      "--encoder-width", "8", "--threads", "1", "--no-progress"])  # fmt: skip
    cli = capsys.readouterr().err.strip()
    assert rc == 2 and len(cli.splitlines()) == 1
    assert msgs[0] == msgs[1] and msgs[0] in cli, (msgs, cli)
    assert "--lr 0.001 saved, 0.1 requested; --encoder-width 4 saved, 8 requested" in msgs[0]
    assert "pass the saved values (--lr 0.001 --encoder-width 4) or drop --resume" in msgs[0]


def test_a_resume_may_change_what_does_not_change_the_run(run, capsys):
    folder, cfg = run
    before = (folder / "config.json").read_text()
    # Typing the run's own values, or only the free ones, resumes (nothing left to train).
    train(TrainConfig(**{**cfg.__dict__, "resume": True, "log_every": 5, "checkpoint_every": 7}))
    assert geopeg_main(["train", "--out", str(folder), "--resume", "--lr", "0.001",
                        "--image-size", "32", "--log-every", "3", "--threads", "1",
                        "--no-progress"]) == 0  # fmt: skip
    assert (folder / "config.json").read_text() == before


def test_every_eval_option_is_declared_free_an_env_setting_or_in_the_resume_key():
    """A new EvalConfig option must be placed: may it differ on a re-run, or not?"""
    import dataclasses

    from geopeg.evaluate import EvalConfig
    from geopeg.evaluate.resume import IN_ENV, RESUME_FREE

    options = {f.name for f in dataclasses.fields(EvalConfig)}
    assert options - RESUME_FREE - IN_ENV == {"run", "checkpoint", "adapter", "adapter_arg",
                                              "max_steps"}  # fmt: skip


def test_quickstart_folder_lets_how_it_runs_differ_and_names_the_rest(tmp_path):
    from geopeg.pipeline.quickstart import QuickstartConfig, _check_same_job
    from geopeg.provenance import save_config

    cfg = QuickstartConfig(out=tmp_path, num_demos=3, steps=4)
    save_config(cfg, tmp_path / "quickstart.json")
    same_job = QuickstartConfig(out=tmp_path, num_demos=3, steps=4, workers=1, videos="none",
                                progress=False)  # fmt: skip
    _check_same_job(same_job, tmp_path / "quickstart.json")
    with pytest.raises(
        GeopegError, match=r"--seed 0 saved, 1 requested; --steps 4 saved, 8 requested"
    ):
        _check_same_job(QuickstartConfig(out=tmp_path, num_demos=3, steps=8, seed=1),
                        tmp_path / "quickstart.json")  # fmt: skip
