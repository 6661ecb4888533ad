"""Fuzzing (issue 7): valid PLY, OBJ, STL, OFF, GLB and glTF files mutated with bit flips,
truncation, duplicated and dropped chunks, fed to the loader, the criteria and the flags (and
the bake once it exists). Nothing but a MeshtoolError may come out, and no case runs longer
than a bound. CI runs a few hundred cases (``CASES_PER_SEED`` x seeds); the long run is
``scripts/fuzz_long.py`` (its case count is in docs/robustness.md)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import hardcases as hc
from meshtool.resources import declared_counts

SEEDS = hc.fuzz_seeds()
CASES_PER_SEED = 35           # x 9 seeds = 315 cases in CI
BOUND_S = 10.0                # per case (a hang guard; a case takes milliseconds)


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """Bake each seed once: the valid seeds are ok, and compiled kernels are loaded before
    the hypothesis deadline starts counting."""
    d = tmp_path_factory.mktemp("warm")
    for key, (name, data, extra) in SEEDS.items():
        sub = d / key
        sub.mkdir()
        for other, b in extra.items():
            (sub / other).write_bytes(b)
        (sub / "baked").mkdir()
        assert hc.run_case(hc.write(sub, name, data), seconds=120,
                           bake_dir=sub / "baked") == "ok", key
    return d


def op_strategy(size: int):
    pos = st.integers(0, max(size - 1, 0))
    return st.one_of(
        st.tuples(st.just("flip"), pos, st.integers(0, 7)),
        st.tuples(st.just("set"), pos, st.sampled_from([0, 0xFF, 0x7F, 0x80, ord("-"), ord("9")])),
        st.tuples(st.just("truncate"), pos),
        st.tuples(st.just("dup"), pos, st.integers(1, 64), pos),
        st.tuples(st.just("drop"), pos, st.integers(1, 64)),
        st.tuples(st.just("insert"), pos, st.binary(min_size=1, max_size=8)),
    )


# derandomize, database and deadline come from the profile (tests/conftest.py: derandomized, no
# database and no deadline in CI; a deadline would turn a slow case on a loaded machine into a
# "flaky" failure: hypothesis re-runs it and fails when the second run is fast. run_case's
# BOUND_S is the hang guard). The case count stays fixed: the check below counts them.
FUZZ_SETTINGS = settings(max_examples=CASES_PER_SEED,
                         suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                HealthCheck.too_slow])


@pytest.mark.parametrize("key", list(SEEDS))
def test_mutated_files_give_a_mesh_or_a_meshtool_error(warm, tmp_path, key):
    name, data, extra = SEEDS[key]
    seen = {}
    counter = iter(range(10**9))
    baked = tmp_path / "baked"
    baked.mkdir()

    @FUZZ_SETTINGS
    @given(ops=st.lists(op_strategy(len(data)), min_size=1, max_size=4))
    def case(ops):
        mutated = hc.mutate(data, ops)
        sub = tmp_path / f"c{next(counter)}"
        sub.mkdir()
        for other, b in extra.items():
            (sub / other).write_bytes(b)
        path = hc.write(sub, name, mutated)
        got = hc.run_case(path, seconds=BOUND_S, bake_dir=baked)   # load, flags, bake, save
        seen[got] = seen.get(got, 0) + 1
        counts = declared_counts(path)          # the memory pre-check never raises either
        assert counts is None or min(counts) >= 0

    case()
    assert sum(seen.values()) >= CASES_PER_SEED // 2
    # which mutations happen to stay loadable depends on the examples hypothesis draws (they
    # differ between a lone run and a full xdist run); that the harness does report "ok" for
    # a harmless mutation is checked deterministically in test_a_harmless_mutation_bakes.


@pytest.mark.parametrize("key", ["ply-binary", "stl-binary", "glb", "glb-quantized", "obj"])
def test_a_harmless_mutation_bakes(warm, tmp_path, key):
    """The lowest mantissa bit of the first vertex's x flipped (or a comment appended to the
    OBJ): the file stays valid, so the fuzz harness (load, flags, bake, save, read back) must
    report "ok"."""
    import numpy as np
    name, data, extra = SEEDS[key]
    if key == "obj":
        mutated = data + b"# a comment the reader must ignore\n"
    else:
        x0 = np.float32(hc.base_mesh()[0][0, 0]).tobytes()
        at = data.find(x0)
        assert at >= 0, "the first vertex's x is stored as float32 in the seed"
        mutated = hc.mutate(data, [("flip", at, 0)])
        assert mutated != data
    baked = tmp_path / "baked"
    baked.mkdir()
    got = hc.run_case(hc.write(tmp_path, name, mutated), seconds=BOUND_S, bake_dir=baked)
    assert got == "ok"


@pytest.mark.parametrize("key", ["ply-binary", "glb", "stl-binary"])
def test_truncations_of_a_binary_file(warm, tmp_path, key):
    """The file cut at ~100 evenly spaced bytes, from 0 to the last byte (all must fail)."""
    name, data, extra = SEEDS[key]
    step = max(1, len(data) // 100)
    results = {}
    for cut in sorted(set(range(0, len(data), step)) | {len(data) - 1}):
        path = hc.write(tmp_path, f"{cut}_{name}", data[:cut])
        results[cut] = hc.run_case(path, seconds=BOUND_S)
    assert all(r != "ok" for r in results.values()), \
        [c for c, r in results.items() if r == "ok"]


def test_mutate_is_deterministic_and_bounded():
    data = bytes(range(100))
    ops = [("flip", 5, 3), ("dup", 10, 20, 95), ("drop", 0, 7), ("truncate", 113),
           ("set", 3, 0xFF), ("insert", 1000, b"ab")]
    out = hc.mutate(data, ops)
    assert out == hc.mutate(data, ops)
    assert len(out) == 100 + 20 - 7 + 2
    assert hc.mutate(b"", ops) == b"ab"
    assert hc.mutate(data, [("truncate", 0)]) == b""
    assert hc.mutate(data, [("flip", 0, 0)])[0] == 1
