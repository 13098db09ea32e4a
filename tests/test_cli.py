import subprocess
import sys
from pathlib import Path

from geopeg.cli import COMMANDS, main


def test_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_unknown_command_is_one_line_error(capsys):
    assert main(["colect"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown command 'colect'" in err and "collect" in err and "\n" not in err


def test_installed_console_script_is_the_cli():
    """The ``geopeg`` entry point the install put next to this interpreter (not ``python -m``)
    runs geopeg.cli:main: its help lists every command."""
    from importlib.metadata import entry_points

    (script,) = entry_points(group="console_scripts", name="geopeg")
    assert script.value == "geopeg.cli:main"
    exe = Path(sys.executable).parent / "geopeg"
    assert exe.is_file(), f"no installed geopeg script at {exe}; run make install"
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stderr == ""
    assert all(f"  {name} " in out.stdout for name in COMMANDS)


def test_help_lines_pair_each_command_with_its_help(capsys):
    assert main(["-h"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name, (_, help_) in COMMANDS.items():
        assert any(line.split() and line.split()[0] == name and help_ in line for line in lines)


def test_version_is_the_package_version():
    from geopeg import __version__

    out = subprocess.run(
        [sys.executable, "-m", "geopeg.cli", "--version"], capture_output=True, text=True
    )
    assert out.stdout.strip() == __version__ and out.stderr == ""


def test_subcommand_help_names_the_subcommand_and_its_options(capsys):
    import pytest

    with pytest.raises(SystemExit) as exit_:
        main(["collect", "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "geopeg collect" in out and "--num-demos" in out and "--variation" in out


def test_bad_input_is_one_line_with_the_command_name(capsys):
    assert main(["collect", "--num-demos", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("geopeg collect: error: ") and err.count("\n") == 1
    assert "--num-demos" in err


def test_condense_box_keeps_the_message_and_drops_descriptions():
    from geopeg.cli import condense_box

    box = "\n".join([
        "╭─ Unrecognized options ─────────────╮",
        "│ Unrecognized options: --num_demo   │",
        "│ ────────────────────────────────── │",
        "│ Perhaps you meant:                 │",
        "│     --num-demos INT                │",
        "│         Number of demos. (default) │",
        "│ ────────────────────────────────── │",
        "│ For full helptext, run geopeg x -h │",
        "╰────────────────────────────────────╯",
    ])  # fmt: skip
    assert condense_box(box) == (
        "Unrecognized options: --num_demo; Perhaps you meant: --num-demos INT"
    )
