"""Shared by the OpenUSD tests: usd-core present (else skip, or fail in CI), usd-core's checks."""

from __future__ import annotations

import os

import pytest


def require_usd():
    """The pxr modules the tests read with; skips (fails in CI, which installs usd-core with
    the test extra) where usd-core is missing."""
    try:
        from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt
    except ImportError:
        msg = "usd-core is not installed: pip install 'meshtool[usd]' (the test extra has it)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return Usd, UsdGeom, UsdShade, Sdf, Vt


def assert_usd_clean(path):
    """usd-core's validators (and ComplianceChecker where it exists) report no error and no
    warning."""
    from meshtool.io.usd_read import usd_validation_errors
    verdict = usd_validation_errors(path)
    assert verdict.checkers, "no usd-core checker ran"
    assert (verdict.errors, verdict.warnings) == ((), ()), str(path)
    return verdict

