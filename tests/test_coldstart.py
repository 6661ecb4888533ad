"""Cold start (issue 17 item 1): the numpy stand-in of an uncompiled criteria kernel gives the
compiled numbers bit for bit, ``jit.is_ready`` never compiles and finds the disk cache, and
``meshtool warmup`` fills the cache (docs/numerics.md, "Cold start")."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest
from click.testing import CliRunner

from meshtool.cli import cli
from meshtool.kernels import jit

fast = pytest.importorskip("meshtool.kernels.criteria_fast")


def _corpus(rng):
    vn = rng.normal(size=(400, 3))
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    vn[:100] = vn[100:200] + 1e-3 * rng.normal(size=(100, 3))          # small angles
    vn[200:250] *= rng.uniform(0.5, 1.5, size=(50, 1))                  # not unit
    vn[250] = 0
    vn[251] = np.nan
    vn[252] *= 1e30
    faces = rng.integers(0, 400, size=(3000, 3))
    faces[:4] = [[250, 1, 2], [251, 3, 4], [252, 5, 6], [7, 7, 8]]
    return vn, faces


@pytest.mark.parametrize("want", [fast.OUTPUTS, ("eta", "bound")], ids=["all", "bake"])
@pytest.mark.parametrize("layout", ["vertex", "corner"])
@pytest.mark.parametrize("in_dtype, dtype", [(np.float32, np.float64), (np.float32, None),
                                             (np.float64, None)])
def test_stand_in_equals_the_compiled_pass_bit_for_bit(monkeypatch, want, layout, in_dtype,
                                                        dtype):
    vn, faces = _corpus(np.random.default_rng(5))
    with np.errstate(over="ignore"):
        vn = vn.astype(in_dtype)
    src = ({"vertex_normals": vn, "faces": faces} if layout == "vertex"
           else {"corner_normals": vn[faces]})
    monkeypatch.setattr(jit, "COLD_FACES", 0)
    compiled = fast.fused(**src, want=want, dtype=dtype)
    calls = []
    monkeypatch.setattr(jit, "COLD_FACES", 10 ** 6)
    monkeypatch.setattr(fast, "_ready", lambda *a: calls.append(a) or False)
    stand_in = fast.fused(**src, want=want, dtype=dtype)
    assert calls, "the stand-in was not taken"
    assert list(stand_in) == list(compiled)
    for name in want:
        assert stand_in[name].dtype == compiled[name].dtype, name
        np.testing.assert_array_equal(stand_in[name], compiled[name], err_msg=name)


def test_large_inputs_and_ready_kernels_run_compiled(monkeypatch):
    vn, faces = _corpus(np.random.default_rng(6))
    monkeypatch.setattr(fast, "face_outputs", lambda *a: pytest.fail("stand-in taken"))
    monkeypatch.setattr(jit, "COLD_FACES", len(faces))          # not below: compiled
    fast.fused(vertex_normals=vn, faces=faces)
    monkeypatch.setattr(jit, "COLD_FACES", 10 ** 6)
    fast.fused(vertex_normals=vn, faces=faces)                   # compiled now: ready


def test_is_ready_never_compiles():
    @numba.njit
    def twice(x):
        return 2 * x

    assert not jit.is_ready(twice, 1.0)
    assert not twice.overloads                                   # the check compiled nothing
    assert twice(1.0) == 2.0
    assert jit.is_ready(twice, 3.0) and not jit.is_ready(twice, np.int64(3))


def test_is_ready_loads_from_the_disk_cache(tmp_path):
    """A second process finds the kernel the first one compiled (and does not compile it)."""
    (tmp_path / "kern.py").write_text(textwrap.dedent("""
        import numba

        @numba.njit(cache=True)
        def triple(x):
            return 3 * x
    """))
    script = textwrap.dedent("""
        import sys
        sys.path.insert(0, sys.argv[1])
        from kern import triple
        from meshtool.kernels import jit
        ready = jit.is_ready(triple, 2.0)
        n_before = len(triple.overloads)
        assert triple(2.0) == 6.0
        print(ready, n_before)
    """)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    import os
    env = dict(os.environ, **env)
    runs = [subprocess.run([sys.executable, "-c", script, str(tmp_path)], env=env, text=True,
                           capture_output=True, check=True).stdout.split() for _ in range(2)]
    assert runs[0] == ["False", "0"]                # cold: nothing to load
    assert runs[1] == ["True", "1"]                 # warm: loaded from disk by the check


def test_warmup_compiles_the_bakes_kernels(monkeypatch):
    from meshtool.cli import warmup
    monkeypatch.setattr(jit, "COLD_FACES", 123)
    seen = []
    real = fast.fused

    def spy(*a, **kw):
        seen.append(jit.COLD_FACES)
        return real(*a, **kw)

    monkeypatch.setattr(fast, "fused", spy)
    secs = warmup.warm(["bake"])
    assert set(secs) == {"bake"} and secs["bake"] > 0
    assert seen and set(seen) == {0}                 # compiled, not the stand-in
    assert jit.COLD_FACES == 123                    # put back
    # the bake's pass (float32 vertex normals through int64 faces, in float64) is ready now
    vn = np.zeros((3, 3), np.float32)
    vn.setflags(write=False)
    f = np.zeros((1, 3), np.int64)
    f.setflags(write=False)
    assert fast._ready(fast._eta_bound_vertex, (vn, f), np.dtype(np.float64))
    # and the vertex split of crease-split normals (the box's corners), for int32 faces
    from meshtool.kernels import split
    fv, bits = np.zeros(3, np.int32), np.zeros((3, 3), np.uint32)
    fv.setflags(write=False)
    bits.setflags(write=False)
    assert jit.is_ready(split._kernel(), fv, bits, 1, np.empty(3, np.int64),
                        np.empty(1, np.int64))


def test_warmup_command_line():
    r = CliRunner().invoke(cli, ["warmup", "--commands", "bake,paint"])
    assert r.exit_code == 2 and "paint (choose from bake, lod, report, render)" in r.output
    r = CliRunner().invoke(cli, ["warmup", "--commands", "bake"])
    assert r.exit_code == 0, r.output
    assert "warmup: bake" in r.output and "warmup: done in" in r.output
    r = CliRunner().invoke(cli, ["warmup", "--commands", "bake", "-q"])
    assert r.exit_code == 0 and r.output == ""


def test_numba_starts_without_importing_scipy_linalg_and_dot_still_compiles():
    """meshtool.kernels.jit answers numba's import-time BLAS probe by whether scipy is
    installed (0.14 s of every command's start went to importing scipy.linalg for it): no
    scipy.linalg after loading a cached kernel, numba still believes BLAS is there, and a
    compiled np.dot imports scipy when it is compiled and gives numpy's answer."""
    code = textwrap.dedent("""
        import sys
        import numpy as np
        from meshtool.kernels import jit
        from meshtool.kernels.geometry import face_areas
        from numba.core.registry import cpu_target
        cpu_target.target_context.refresh()          # what the first cached kernel does
        face_areas(np.eye(3), np.array([[0, 1, 2]]))
        import numba.np.arraymath as am
        print("linalg" if "scipy.linalg" in sys.modules else "no-linalg", am._HAVE_BLAS)
        import numba
        dot = numba.njit(lambda a, b: np.dot(a, b))
        a = np.arange(6.0).reshape(2, 3)
        assert np.array_equal(dot(a, a.T), a @ a.T)
        print("dot ok", "scipy.linalg" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split("\n")
    assert out[0] == "no-linalg True" and out[1] == "dot ok True"


def test_prestart_imports_numba_on_a_background_thread_once():
    """bake_file starts numba's import and contexts while the input is read
    (meshtool.kernels.prestart): a fresh process gets numba from the background thread,
    once; where numba is imported already nothing starts; the bake's output is the one
    without it, byte for byte."""
    code = textwrap.dedent("""
        import sys
        from meshtool.kernels import prestart
        assert "numba" not in sys.modules
        first = prestart.prestart()
        second = prestart.prestart()
        started = prestart._thread
        prestart.wait()
        # numba came from that thread: this one imported nothing since
        print(first, second, started is not None and not started.is_alive(),
              "numba" in sys.modules, "meshtool.kernels.jit" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out == ["True", "False", "True", "True", "True"]
    import meshtool.kernels.prestart as ps
    assert "numba" in sys.modules and ps.prestart() is False


def test_bake_with_prestart_writes_the_same_bytes(tmp_path):
    """The same bake in a fresh process with the background start and without it (numba
    imported first): the same output bytes."""
    import os
    src = os.path.join(os.path.dirname(__file__), "..", "data", "default.ply")
    code = textwrap.dedent("""
        import sys
        if sys.argv[2] == "early":
            import numba  # noqa: F401  (prestart then starts nothing)
        from meshtool.bake.file import bake_file
        from meshtool.bake.records import BakeParameters
        from meshtool.kernels import prestart
        bake_file(sys.argv[1], sys.argv[3], params=BakeParameters())
        print(prestart._thread is not None)
    """)
    started = []
    for mode in ("early", "prestart"):
        out = subprocess.run([sys.executable, "-c", code, src, mode, str(tmp_path / f"{mode}.ply")],
                             capture_output=True, text=True, timeout=300, check=True).stdout
        started.append(out.split()[-1])
    assert started == ["False", "True"]
    assert (tmp_path / "early.ply").read_bytes() == (tmp_path / "prestart.ply").read_bytes()


def test_prestart_while_the_main_thread_defines_and_runs_a_kernel():
    """The background start and a kernel defined and called on the main thread at once (what
    `meshtool bake` does: it starts the background first, then imports modules that define
    kernels): no lock-order deadlock between numba's context locks and its compiler lock
    (the first version took them the other way round and hung every time here)."""
    code = textwrap.dedent("""
        from meshtool.kernels import prestart
        prestart.prestart()
        import numpy as np
        from meshtool.kernels.geometry import face_areas
        print(face_areas(np.eye(3), np.array([[0, 1, 2]]))[0])
    """)
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=120, check=True).stdout
        assert float(out) == pytest.approx(np.sqrt(3) / 2)
