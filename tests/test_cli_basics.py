"""CLI basics: --help is fast to import (no numba/pymeshlab/matplotlib) and lists every command."""

import subprocess
import sys

from meshtool.cli import COMMANDS


def test_help_does_not_import_heavy_modules():
    code = ("import sys; from meshtool.cli import main; rc = main(['--help']); "
            "heavy = [m for m in ('numba', 'pymeshlab', 'matplotlib', 'igl', 'trimesh') if m in sys.modules]; "
            "print('HEAVY', heavy); sys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "HEAVY []" in out.stdout
    for name in COMMANDS:
        assert name in out.stdout


def test_python_dash_m_help():
    out = subprocess.run([sys.executable, "-m", "meshtool", "--help"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0
    assert "Usage: meshtool" in out.stdout


def test_unknown_command_is_usage_error():
    out = subprocess.run([sys.executable, "-m", "meshtool", "no-such-command"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
