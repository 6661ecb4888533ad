"""Calls the public signatures must reject (tests/test_api.py expects mypy errors here)."""

from __future__ import annotations

import meshtool

mesh = meshtool.load("data/default.ply")
meshtool.bake(mesh, criterion="nope")
meshtool.bake_files(["assets/"], "baked/", jobs="2")
