"""The batch engine (meshtool.batch.run_files) and the local pool: input order, captured
warnings, a worker that dies, the largest files first."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np
import pytest

from meshtool.batch import run_files
from meshtool.batch.engine import largest_first


@dataclass(frozen=True)
class Rec:
    item: object
    pid: int
    warnings: tuple = ()


def square(x):
    return Rec(x * x, os.getpid())


def noisy(x):
    with np.errstate(all="warn"):
        np.log(np.zeros(1) + (0.0 if x == 1 else 1.0))      # RuntimeWarning on item 1
    warnings.warn("once", UserWarning)
    warnings.warn("once", UserWarning)
    return Rec(x, os.getpid())


def die_on_three(x):
    if x == 3:
        os._exit(1)                  # the worker process dies (as under the OOM killer)
    return Rec(x, os.getpid())


def _failed(item, reason):
    return Rec(("failed", reason), os.getpid())


@pytest.mark.parametrize("jobs", [1, 2])
def test_records_come_back_in_input_order(jobs):
    seen = []
    out = run_files(square, list(range(7)), jobs=jobs, progress=seen.append)
    assert [r.item for r in out] == [k * k for k in range(7)]
    assert sorted(r.item for r in seen) == sorted(r.item for r in out)
    pids = {r.pid for r in out}
    assert (pids == {os.getpid()}) if jobs == 1 else (os.getpid() not in pids)


@pytest.mark.parametrize("jobs", [1, 2])
def test_python_warnings_become_the_files_warnings(jobs, recwarn):
    out = run_files(noisy, [0, 1], jobs=jobs)
    assert out[0].warnings == ("UserWarning: once (2 times)",)
    assert out[1].warnings[0].startswith("RuntimeWarning: divide by zero")
    assert out[1].warnings[1:] == ("UserWarning: once (2 times)",)
    assert not [w for w in recwarn if "once" in str(w.message)]   # none reached the caller


@pytest.mark.slow
def test_a_worker_that_dies_fails_its_file_alone_and_the_pool_heals():
    """One file kills its worker every time: it fails with the reason; every other file,
    queued on the broken pool too, runs again on a fresh pool and succeeds."""
    out = run_files(die_on_three, list(range(6)), jobs=2, failed=_failed)
    assert [r.item for r in out if r.item != ("failed", out[3].item[1])] == [0, 1, 2, 4, 5]
    assert out[3].item[0] == "failed" and "died each time" in out[3].item[1]
    assert "BrokenProcessPool" in out[3].item[1]


def test_the_largest_files_start_first():
    sizes = [5, None, 50, 5, 7]
    assert largest_first(sizes, lambda s: s) == [2, 4, 0, 3, 1]
    assert largest_first(sizes, None) == [0, 1, 2, 3, 4]
