"""The command and option lists of README.md, docs/DESIGN.md and the data README agree with
the CLI itself: ``geopeg.cli.COMMANDS``, the subcommand tables of ``geopeg objects`` and
``geopeg data``, and every ``--option`` a ``geopeg <command>`` example names is one that
command's tyro config takes (read from its ``--help``)."""

from __future__ import annotations

import contextlib
import fnmatch
import functools
import io
import re
import sys
from pathlib import Path

import pytest

from geopeg.cli import COMMANDS, main
from geopeg.data.cli import DATA_SUBCOMMANDS
from geopeg.objects.cli import SUBCOMMANDS as OBJECTS_SUBCOMMANDS

ROOT = Path(__file__).resolve().parents[1]
DOCS = {
    "README.md": ROOT / "README.md",
    "DESIGN.md": ROOT / "docs" / "DESIGN.md",
    "data/README.md": ROOT / "src" / "geopeg" / "data" / "README.md",
}
SUBCOMMANDS = {"objects": OBJECTS_SUBCOMMANDS, "data": DATA_SUBCOMMANDS}
FLAG = re.compile(r"--[a-z0-9][a-z0-9_-]*(?:\.[a-z0-9*][a-z0-9_*-]*)*")


@functools.cache
def help_flags(argv: tuple[str, ...]) -> frozenset[str]:
    """The options ``geopeg <argv> --help`` lists."""
    out, saved = io.StringIO(), sys.argv
    try:
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exit_:
            main([*argv, "--help"])
    finally:
        sys.argv = saved  # main() sets it for tyro's usage line
    assert exit_.value.code in (0, None), argv
    return frozenset(FLAG.findall(out.getvalue()))


def code_examples(text: str) -> list[str]:
    """Every ``geopeg <word> ...`` example: one per inline code span, and one per command in
    a fenced block (its continuation lines, indented or after a trailing backslash, joined)."""
    found = [m.group(1) for m in re.finditer(r"`(geopeg [a-z][^`]*)`", text)]
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            stripped = line.lstrip("$ ").split("#")[0]
            if stripped.startswith("geopeg "):
                found.append(stripped)
            elif found and line.startswith(" ") and found[-1].startswith("geopeg "):
                found[-1] += " " + line.strip()
    return [" ".join(e.replace("\\", " ").split()) for e in found if not e.startswith("geopeg <")]


def example_command(example: str) -> tuple[str, ...]:
    """``geopeg data view F --demo 3`` -> ``("data", "view")``; one word for the others."""
    words = example.split()
    name = words[1].rstrip(":")
    if name in SUBCOMMANDS and len(words) > 2 and words[2] in SUBCOMMANDS[name]:
        return (name, words[2])
    return (name,)


@pytest.mark.parametrize("doc", sorted(DOCS))
def test_every_example_names_a_real_command_and_its_real_options(doc):
    examples = code_examples(DOCS[doc].read_text())
    assert examples, doc  # the parser found the examples at all
    wrong = []
    for example in examples:
        command = example_command(example)
        if command[0] not in COMMANDS:
            wrong.append(f"{example!r}: no command {command[0]!r}")
            continue
        known = help_flags(command)
        for flag in FLAG.findall(example):
            if not any(fnmatch.fnmatchcase(k, flag) or k == flag for k in known):
                wrong.append(f"{example!r}: geopeg {' '.join(command)} has no {flag}")
    assert wrong == []


def test_readme_opening_lists_every_command_and_data_subcommand():
    """The two commands and the pipeline table, before "Every command takes --help"."""
    readme = DOCS["README.md"].read_text()
    opening = readme[: readme.index("Every command takes")]
    assert {m.group(1) for m in re.finditer(r"`geopeg ([a-z]+)", opening)} == set(COMMANDS)
    table = opening[opening.index("## The pipeline") :]
    data_row = re.search(r"`geopeg data ([a-z/]+) FILE`", table)
    assert data_row is not None
    assert data_row.group(1).split("/") == list(DATA_SUBCOMMANDS)


def test_design_commands_paragraph_is_the_commands_table():
    design = DOCS["DESIGN.md"].read_text()
    section = design[design.index("## CLI") : design.index("## objects")]
    listed = dict(re.findall(r"`([a-z]+) -> (geopeg[\w.]+:\w+)`", section))
    assert listed == {name: target for name, (target, _) in COMMANDS.items()}
    for name, table in SUBCOMMANDS.items():
        subs = re.search(rf"`{name} -> [^`]+` \(sub: ([a-z, ]+)\)", section)
        assert subs is not None, name
        assert subs.group(1).split(", ") == list(table), name


def test_the_checker_catches_a_wrong_option_and_a_wrong_subcommand_list():
    """The parsing above is not vacuous: a made-up option and a stale list are found."""
    example = code_examples("run `geopeg collect --num-demos 3 --made-up 1` now")[0]
    assert example_command(example) == ("collect",)
    assert "--num-demos" in help_flags(("collect",))
    assert "--made-up" not in help_flags(("collect",))
    block = "```\ngeopeg data view F --demo 3 \\\n  --fps 5\ngeopeg eval --run R\n```"
    assert code_examples(block) == ["geopeg data view F --demo 3 --fps 5", "geopeg eval --run R"]
    assert example_command(code_examples(block)[0]) == ("data", "view")


def _named(text: str, field: str) -> bool:
    """Whether ``text`` names a config field: as its flag (``--max-frames``), its own name
    (``max_steps``) or, for a custom range, the short form ``--custom-xt/-zt``."""
    dashed = field.replace("_", "-")
    short = "-" + dashed.removeprefix("custom-") if field.startswith("custom_") else None
    return any(w in text for w in (f"--{dashed}", f"`{field}`", dashed, short) if w)


def test_data_readme_resume_paragraph_names_every_setting_the_resume_compares():
    """src/geopeg/data/README.md lists what ``collect --resume`` compares (data/resume.py:
    every EnvConfig field a collection records, ``shapes``, and every key of
    ``collect_settings``, the expert's fields one by one) and what may change; every other
    CollectConfig option is one of those, so a new setting must be placed in the paragraph."""
    import dataclasses

    from geopeg.data.collect import CollectConfig, env_config_from
    from geopeg.data.resume import collect_settings
    from geopeg.expert import ExpertConfig

    text = DOCS["data/README.md"].read_text()
    section = text[text.index("## Crash safety and --resume") : text.index("## Modules")]
    compared = section[section.index("`--resume` only continues") : section.index("Only `--")]
    may_change = section[section.index("Only `--") : section.index("refuses in one line")]
    cfg = CollectConfig()
    env_fields = sorted(env_config_from(cfg).to_dict())
    settings = sorted(collect_settings(cfg))
    expert = [f.name for f in dataclasses.fields(ExpertConfig)]
    missing = [f for f in (*env_fields, *settings, *expert, "shapes") if not _named(compared, f)]
    assert missing == [], f"data/README.md's resume paragraph does not name {missing}"
    placed = {*env_fields, *settings, "shapes", "objects"}
    # The test suite's env hooks (a fake env) are recorded through env_args' env name.
    hooks = {"env_entry", "env_config_entry"}
    free = [f.name for f in dataclasses.fields(CollectConfig)
            if f.name not in placed | hooks and not _named(may_change, f.name)]  # fmt: skip
    assert set(free) <= {"out", "resume", "overwrite"}, free  # the paragraph's own subject
    assert all(_named(section, f) for f in free)
    assert not _named(compared, "not_a_setting") and _named("`--custom-xt/-zt`", "custom_zt")
