"""The API keeps the README's promises (issue 14, item 7): errors name the path or parameter
without array reprs, thresholds are numbers in [0, 1], a scene may be a Scene, a path or a
dict, one name means one thing, the package ships py.typed and its signatures type-check."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import meshtool
from meshtool.errors import BadParameterError, MeshtoolError, describe_value
from meshtool.mesh import Mesh

REPO = Path(__file__).resolve().parent.parent


def _tri():
    n = np.tile([0.0, 0.0, 1.0], (1, 3, 1))
    return Mesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]],
                corner_normals=n, vertex_normals=n[0])


@pytest.mark.parametrize("value, words", [
    ("abc", "threshold must be a number in [0, 1], got str 'abc'"),
    (True, "threshold must be a number in [0, 1], got bool True"),
    (-0.1, "threshold must be a finite number in [0, 1], got -0.1"),
    (1.5, "threshold must be a finite number in [0, 1], got 1.5"),
    (float("nan"), "threshold must be a finite number in [0, 1], got nan"),
    (float("inf"), "threshold must be a finite number in [0, 1], got inf"),
    (np.zeros(10 ** 6), "threshold must be a number in [0, 1], got an array of shape "
                        "(1000000,), dtype float64"),
])
def test_a_bad_threshold_is_one_clear_parameter_error(value, words, tmp_path):
    for call in (lambda: meshtool.bake(_tri(), threshold=value),
                 lambda: meshtool.bake_files([tmp_path], tmp_path / "o", threshold=value)):
        with pytest.raises(BadParameterError) as err:
            call()
        assert str(err.value) == words
        assert isinstance(err.value, MeshtoolError) and len(str(err.value)) < 200


def test_thresholds_at_the_ends_and_numpy_numbers_are_accepted():
    for t in (0, 1, 0.0, 1.0, np.float32(0.01), np.int64(0)):
        r = meshtool.bake(_tri(), threshold=t)
        assert r.params.threshold == float(t) and type(r.params.threshold) is float


@pytest.mark.parametrize("make", [
    lambda: meshtool.bake(np.zeros((10 ** 6, 3))),
    lambda: meshtool.bake(_tri(), scene=np.zeros((1000, 1000))),
    lambda: meshtool.bake(_tri(), crease_angle_deg=np.ones(10 ** 5)),
    lambda: meshtool.load("x.ply", crease_angle_deg=np.ones(10 ** 5)),
    lambda: meshtool.lod_statistics(_tri(), thresholds=(np.arange(10 ** 5),)),
])
def test_errors_with_big_arrays_carry_no_array_repr(make):
    with pytest.raises(MeshtoolError) as err:
        make()
    text = str(err.value)
    assert len(text) < 300 and "array of shape" in text and "0., 0." not in text, text


def test_describe_value_is_short():
    assert describe_value(np.zeros((3, 4))) == "an array of shape (3, 4), dtype float64"
    assert describe_value(np.float64(0.5)) == "0.5"
    assert describe_value("x" * 500).endswith("...") and len(describe_value("x" * 500)) == 60
    assert describe_value(list(range(100))) == "a list of 100 items"


def test_scene_may_be_a_scene_a_path_or_a_dict(tmp_path):
    d = {"lights": [{"type": "directional", "direction": [0, 0, -1]}],
         "budgets": {"diffuse": 0.002}}
    path = tmp_path / "scene.json"
    import json
    path.write_text(json.dumps(d))
    scene = meshtool.load_scene(path)
    results = [meshtool.bake(_tri(), scene=s) for s in (scene, path, str(path), d)]
    assert {r.params.threshold for r in results} == {0.002}           # the scene's budget
    assert len({r.params.scene for r in results}) == 1                  # one content hash
    with pytest.raises(BadParameterError, match="scene must be a Scene, a scene file path or a dict"):
        meshtool.bake(_tri(), scene=42)
    with pytest.raises(BadParameterError, match="direction"):
        meshtool.bake(_tri(), scene={"lights": [{"type": "directional", "direction": [0, 0, 0]}]})


def test_render_the_function_and_the_package_have_distinct_names():
    import meshtool.render.core  # noqa: F401 - the import that used to shadow the function
    mesh = _tri()
    img = meshtool.render_image(mesh, size=(8, 8))
    assert img.shape == (8, 8, 3) and img.dtype == np.uint8
    assert meshtool.render.render_views is meshtool.render.core.render_views
    with pytest.warns(DeprecationWarning, match="meshtool.render_image"):
        old = meshtool.render(mesh, size=(8, 8))          # the package, called: still renders
    np.testing.assert_array_equal(old, img)
    from meshtool.render import render
    assert render is meshtool.render_image
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert callable(meshtool.render) and meshtool.render_image(mesh, size=(4, 4)).shape[0] == 4


def test_the_package_ships_py_typed():
    assert (Path(meshtool.__file__).parent / "py.typed").is_file()
    import tomllib
    data = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "py.typed" in data["tool"]["setuptools"]["package-data"]["meshtool"]


@pytest.mark.slow
def test_public_signatures_type_check():
    """mypy on a small program using the API as the README does (no error), and on calls the
    signatures must reject (one error each: a criterion that is not one, jobs as a string)."""
    pytest.importorskip("mypy")

    def mypy(name):
        return subprocess.run([sys.executable, "-m", "mypy", "--ignore-missing-imports",
                               "--follow-imports=silent", "--no-error-summary",
                               "--cache-dir", "/dev/null", str(REPO / "tests" / "typing" / name)],
                              capture_output=True, text=True, timeout=600, cwd=REPO,
                              env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})

    ok = mypy("usage.py")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = mypy("misuse.py")
    lines = [ln for ln in bad.stdout.splitlines() if ": error:" in ln]
    assert len(lines) == 2, bad.stdout
    assert '"criterion" to "bake"' in lines[0] and '"jobs" to "bake_files"' in lines[1]
