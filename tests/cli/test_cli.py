import subprocess
import sys

from bullseye import __version__
from bullseye.cli import main


def test_version_and_help(capsys):
    out = subprocess.run(
        [sys.executable, "-m", "bullseye", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and __version__ in out.stdout
    assert main([]) == 0
    assert "COMMAND" in capsys.readouterr().out


def test_unknown_command_is_one_line_exit_2():
    out = subprocess.run(
        [sys.executable, "-m", "bullseye", "frobnicate"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1
