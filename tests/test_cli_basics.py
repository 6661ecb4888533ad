"""CLI basics: --help is fast to import (no numba/pymeshlab/matplotlib/pxr) and lists every command."""

import subprocess
import sys

from meshtool.cli import COMMANDS


def test_help_does_not_import_heavy_modules():
    code = ("import sys; from meshtool.cli import main; rc = main(['--help']); "
            "heavy = [m for m in ('numba', 'pymeshlab', 'matplotlib', 'igl', 'trimesh', 'moderngl', 'pxr') if m in sys.modules]; "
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


def test_cli_runs_blas_on_one_thread_unless_the_user_says_otherwise():
    """Set before numpy is imported (OpenBLAS reads it then): meshtool calls BLAS only on
    (N, 3) arrays, and idle OpenBLAS threads spin, taking a core from the compiled kernels."""
    import os
    code = ("import os, sys; from meshtool.cli import main; main(['--version']); "
            "assert 'numpy' not in sys.modules; "
            "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['MKL_NUM_THREADS'])")
    base = {k: v for k, v in os.environ.items()
            if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    for extra, want in (({}, "1 1"), ({"OPENBLAS_NUM_THREADS": "4"}, "4 1")):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env={**base, **extra}, timeout=60)
        assert r.returncode == 0, r.stderr
        assert r.stdout.split("\n")[-2] == want, r.stdout
