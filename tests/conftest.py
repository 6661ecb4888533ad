"""Shared fixtures: the public mesh set in ../shared (skipped with a reason when absent), and
the hypothesis settings profiles.

Hypothesis profiles (``--hypothesis-profile=NAME`` or ``HYPOTHESIS_PROFILE=NAME``; default ``ci``):

- ``ci``: derandomized (the examples are a function of the test's code, the same on every run
  and machine), no deadline (a loaded CI machine must not turn slowness into a failure), a fixed
  number of examples, no example database (nothing carried between runs), and the blob that
  reproduces a failure printed. ``scripts/test.sh`` selects it.
- ``dev``: random examples on every run (new ones each time), the local example database, so a
  failure found once is replayed first next time.
- ``fuzz``: random, many examples (``MESHTOOL_FUZZ_EXAMPLES``, default 2,000), no database;
  what ``scripts/fuzz_long.py --properties`` runs.
"""

from __future__ import annotations

import contextlib
import os
import signal
from pathlib import Path

import pytest
from hypothesis import settings

#: examples per property test in CI (the ``ci`` profile); the fuzz profile runs many more
CI_EXAMPLES = 40

settings.register_profile("ci", derandomize=True, deadline=None, max_examples=CI_EXAMPLES,
                          database=None, print_blob=True)
settings.register_profile("dev", derandomize=False, deadline=None, max_examples=CI_EXAMPLES,
                          print_blob=True)
settings.register_profile("fuzz", derandomize=False, deadline=None, database=None,
                          max_examples=int(os.environ.get("MESHTOOL_FUZZ_EXAMPLES", "2000")),
                          print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# the compiled kernels are what the tests test: no numpy stand-in while a kernel is not in
# numba's cache yet (kernels.jit.COLD_FACES; tests/test_coldstart.py tests that path), also
# in the CLI subprocesses the tests start
os.environ["MESHTOOL_COLD_FACES"] = "0"

REPO = Path(__file__).resolve().parent.parent
SHARED_MESHES = Path(os.environ.get("MESHTOOL_SHARED_MESHES", REPO.parent / "shared" / "data" / "meshes"))


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    """Path of ../shared/data/meshes; skips the test when the folder is absent."""
    if not (SHARED_MESHES / "MANIFEST.md").is_file():
        pytest.skip(f"shared mesh set not found at {SHARED_MESHES}")
    return SHARED_MESHES


def shared_mesh_files():
    """Every mesh file (or glTF entry file) of the shared set, for parametrize (empty if absent)."""
    if not SHARED_MESHES.is_dir():
        return []
    exts = {".ply", ".obj", ".stl", ".off", ".gltf", ".glb"}
    return sorted(p for p in SHARED_MESHES.rglob("*") if p.suffix.lower() in exts)


def ctrl_c_live() -> None:
    """``preexec_fn`` of a child that a test interrupts: SIGINT as a terminal gives it. A
    process started in the background by a non-interactive shell (``cmd &``, as a CI runner
    may start the suite) inherits SIGINT ignored, and Python then never raises
    KeyboardInterrupt: the test would test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def survival_module():
    """scripts/survival.py as a module (the survival matrix and its face matcher)."""
    import importlib.util
    import sys
    if "survival" not in sys.modules:
        path = Path(__file__).resolve().parent.parent / "scripts" / "survival.py"
        spec = importlib.util.spec_from_file_location("survival", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["survival"] = mod        # dataclasses look their module up while defined
        spec.loader.exec_module(mod)
    return sys.modules["survival"]


@contextlib.contextmanager
def stand_ins(cold: bool):
    """Every kernel call takes its numpy stand-in (``cold``) or the compiled kernel
    (``meshtool.kernels.jit.COLD_FACES`` and ``is_ready`` set for the block)."""
    from meshtool.kernels import jit
    before = jit.COLD_FACES, jit.is_ready
    jit.COLD_FACES = 10 ** 9 if cold else 0
    if cold:
        jit.is_ready = lambda *a: False
    try:
        yield
    finally:
        jit.COLD_FACES, jit.is_ready = before


def cold_env(**kw) -> dict:
    """This process's environment for a child meshtool run: no ``MESHTOOL_COLD_FACES`` (the
    suite's 0), the repository on ``PYTHONPATH``, then ``kw``."""
    env = {k: v for k, v in os.environ.items() if k != "MESHTOOL_COLD_FACES"}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    env.update({k: str(v) for k, v in kw.items()})
    return env


#: Runs the CLI in this process, then prints how many meshtool kernels numba compiled (cache
#: misses: a kernel loaded from the cache is no miss).
_COUNTING = """
import gc, sys
from numba.core.dispatcher import Dispatcher
from meshtool.cli import cli
code = cli.main(sys.argv[1:], prog_name="meshtool", standalone_mode=False)
misses = sorted(d.py_func.__qualname__ for d in gc.get_objects()
                if isinstance(d, Dispatcher) and d.py_func.__module__.startswith("meshtool")
                for _ in range(sum(d.stats.cache_misses.values())))
print("MISSES", len(misses), *misses)
"""


def kernel_misses(argv, env) -> tuple[int, list]:
    """``meshtool ARGV`` in a child process with ``env``: how many meshtool kernels it
    compiled, and their names."""
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-c", _COUNTING, *map(str, argv)], env=env,
                          cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    line = [x for x in proc.stdout.splitlines() if x.startswith("MISSES")][-1].split()
    return int(line[1]), line[2:]
