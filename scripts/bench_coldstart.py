"""Cold start against warm: whole-process wall times of meshtool commands (issue 17 item 1).

A *cold* run starts with an empty numba compile cache (a fresh ``NUMBA_CACHE_DIR``, so every
compiled kernel the command uses is compiled in that process); a *warm* run uses a cache the
same command filled before. Runs are interleaved (cold, warm, cold, warm ...) and the medians
are reported with the ratio cold / warm per command, the goal being <= 4 for a 20k-face mesh.

Usage::

    python scripts/bench_coldstart.py [--mesh data/default.ply] [--runs 5]
        [--commands bake,lod,report,render] [--json PATH]

Only the standard library: each run is ``python -m meshtool CMD ...`` in a subprocess timed
from its start to its exit (``time.perf_counter``), its output in a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The command lines timed, ``{mesh}`` and ``{out}`` filled in per run.
COMMANDS = {
    "bake": ["bake", "{mesh}", "-o", "{out}/bake", "-q"],
    "lod": ["lod", "{mesh}", "-o", "{out}/lod.json", "-q"],
    "report": ["report", "{mesh}", "-o", "{out}/report", "--no-pictures", "-q"],
    "render": ["render", "{mesh}", "-o", "{out}/render.png", "--size", "128x128",
               "--method", "adaptive"],
    "warmup": ["warmup", "-q"],
}


def _run(argv, cache_dir) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    with tempfile.TemporaryDirectory() as out:
        args = [a.format(mesh=ARGS.mesh, out=out) for a in argv]
        t = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "meshtool", *args], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        dt = time.perf_counter() - t
    if proc.returncode:
        raise SystemExit(f"meshtool {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    return dt


def main(argv=None) -> int:
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="data/default.ply")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--commands", default="bake,lod,report,render")
    ap.add_argument("--json", dest="json_path")
    ARGS = ap.parse_args(argv)
    names = ARGS.commands.split(",")
    unknown = set(names) - set(COMMANDS)
    if unknown:
        ap.error(f"unknown commands {sorted(unknown)} (choose from {', '.join(COMMANDS)})")
    record = {"benchmark": "coldstart", "mesh": ARGS.mesh, "runs": ARGS.runs, "commands": {}}
    with tempfile.TemporaryDirectory() as root:
        for name in names:
            warm_cache = Path(root) / f"warm-{name}"
            _run(COMMANDS[name], warm_cache)                 # fills the warm cache
            cold, warm = [], []
            for r in range(ARGS.runs):
                cold.append(_run(COMMANDS[name], Path(root) / f"cold-{name}-{r}"))
                warm.append(_run(COMMANDS[name], warm_cache))
            c, w = statistics.median(cold), statistics.median(warm)
            record["commands"][name] = {"cold_s": cold, "warm_s": warm, "cold_median_s": c,
                                        "warm_median_s": w, "ratio": c / w}
            print(f"{name:8s} cold {c:6.2f} s  warm {w:6.2f} s  cold/warm {c / w:5.2f}  "
                  f"(medians of {ARGS.runs}, interleaved)", flush=True)
    if ARGS.json_path:
        Path(ARGS.json_path).write_text(json.dumps(record, indent=1) + "\n")
    return 0


ARGS = None

if __name__ == "__main__":
    sys.exit(main())
