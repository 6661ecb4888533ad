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


def test_the_program_ends_without_teardown_after_its_exit_handlers(tmp_path):
    """meshtool.cli.entry (the console script, python -m meshtool): the exit code of main,
    the atexit handlers run, everything printed reaches a pipe; then os._exit, so a finalizer
    of the interpreter's teardown never runs."""
    code = ("import atexit, sys\n"
            "atexit.register(lambda: print('handler ran'))\n"
            "class Late:\n    def __del__(self): print('teardown ran')\n"
            "keep = Late()\nsys.argv = ['meshtool'] + sys.argv[1:]\n"
            "from meshtool.cli import entry\nentry()\n")
    ok = subprocess.run([sys.executable, "-c", code, "--version"], capture_output=True,
                        text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.split("\n")[:2] == ["meshtool, version " + ok.stdout.split()[2],
                                         "handler ran"]
    assert "teardown ran" not in ok.stdout
    bad = subprocess.run([sys.executable, "-c", code, "bake", str(tmp_path / "none.ply"),
                          "-o", str(tmp_path / "out")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 1 and "none.ply" in bad.stderr and "handler ran" in bad.stdout
    usage = subprocess.run([sys.executable, "-m", "meshtool", "bake"], capture_output=True,
                           text=True, timeout=60)
    assert usage.returncode == 2 and "Usage" in usage.stderr
