import subprocess
import sys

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


def test_console_script_runs():
    out = subprocess.run(
        [sys.executable, "-m", "geopeg.cli", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and out.stdout.strip()
