"""Cold start against warm: whole-process wall times of meshtool commands (issue 17 item 1).

A *cold* run starts with an empty numba compile cache (a fresh ``NUMBA_CACHE_DIR``: every
kernel the command uses is compiled in that process, or replaced by its numpy stand-in where
the mesh is small); a *warm* run uses a cache the same command filled before with the
stand-ins off (``MESHTOOL_COLD_FACES=0``), so that it runs the compiled kernels. Runs are interleaved (cold, warm, cold, warm ...) and the medians
are reported with the ratio cold / warm per command, the goal being <= 4 for a 20k-face mesh.
Each run's wall time and CPU time (user + system of the child process, from
``resource.getrusage(RUSAGE_CHILDREN)`` deltas: steadier than wall time on a loaded machine)
are recorded; the ratio is given for both.

``--trees A,B`` compares source trees (e.g. main's checkout and a branch) in the same run:
each run puts one tree first on ``PYTHONPATH``, and the trees take turns within every
cold/warm pair, so that both see the same machine load.

Usage::

    python scripts/bench_coldstart.py [--mesh data/default.ply] [--runs 5]
        [--commands bake,lod,report,render] [--trees PATH,PATH] [--json PATH]

Only the standard library: each run is ``python -m meshtool CMD ...`` in a subprocess timed
from its start to its exit (``time.perf_counter``), its output in a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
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
    "render-exact": ["render", "{mesh}", "-o", "{out}/render.png", "--size", "128x128",
                     "--method", "exact"],
    "render-none": ["render", "{mesh}", "-o", "{out}/render.png", "--size", "128x128",
                    "--method", "none"],
    "render-default": ["render", "{mesh}", "-o", "{out}/render.png"],   # 512x512, adaptive
    "warmup": ["warmup", "-q"],
}


def _run(argv, cache_dir, tree=None, compile_all=False) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one ``meshtool`` process; ``compile_all``: with the
    numpy stand-ins off (``MESHTOOL_COLD_FACES=0``), so that it compiles every kernel it
    uses into the cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    env.pop("MESHTOOL_COLD_FACES", None)
    if compile_all:
        env["MESHTOOL_COLD_FACES"] = "0"
    if tree:
        env["PYTHONPATH"] = os.pathsep.join([tree, *filter(None, [os.environ.get("PYTHONPATH")])])
    with tempfile.TemporaryDirectory() as out:
        args = [a.format(mesh=ARGS.mesh, out=out) for a in argv]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        # run from the output folder: ``-m`` puts the working directory first on sys.path,
        # where a checkout would shadow the tree asked for
        proc = subprocess.run([sys.executable, "-m", "meshtool", *args], env=env, cwd=out,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        dt = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise SystemExit(f"meshtool {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return dt, cpu


def _summary(cold, warm) -> dict:
    cw, cc = statistics.median(c[0] for c in cold), statistics.median(c[1] for c in cold)
    ww, wc = statistics.median(w[0] for w in warm), statistics.median(w[1] for w in warm)
    return {"cold_s": [c[0] for c in cold], "warm_s": [w[0] for w in warm],
            "cold_cpu_s": [c[1] for c in cold], "warm_cpu_s": [w[1] for w in warm],
            "cold_median_s": cw, "warm_median_s": ww, "ratio": cw / ww,
            "cold_cpu_median_s": cc, "warm_cpu_median_s": wc, "cpu_ratio": cc / wc}


def main(argv=None) -> int:
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="data/default.ply")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--commands", default="bake,lod,report,render")
    ap.add_argument("--trees", default="",
                    help="comma-separated source trees to compare (default: the installed one)")
    ap.add_argument("--json", dest="json_path")
    ARGS = ap.parse_args(argv)
    ARGS.mesh = str(Path(ARGS.mesh).resolve())
    names = ARGS.commands.split(",")
    unknown = set(names) - set(COMMANDS)
    if unknown:
        ap.error(f"unknown commands {sorted(unknown)} (choose from {', '.join(COMMANDS)})")
    trees = ([str(Path(t).resolve()) for t in ARGS.trees.split(",") if t]
             or [os.environ.get("PYTHONPATH") or str(Path(__file__).resolve().parent.parent)])
    record = {"benchmark": "coldstart", "mesh": ARGS.mesh, "runs": ARGS.runs,
              "trees": trees, "commands": {}}
    with tempfile.TemporaryDirectory() as root:
        for name in names:
            cold = {t: [] for t in trees}
            warm = {t: [] for t in trees}
            for k, tree in enumerate(trees):
                # fills the warm cache with every kernel compiled, as `meshtool warmup`
                # would (a run with the stand-ins would leave it empty)
                _run(COMMANDS[name], Path(root) / f"warm-{name}-{k}", tree, compile_all=True)
            for r in range(ARGS.runs):
                for k, tree in enumerate(trees):
                    cold[tree].append(_run(COMMANDS[name], Path(root) / f"cold-{name}-{k}-{r}",
                                           tree))
                    warm[tree].append(_run(COMMANDS[name], Path(root) / f"warm-{name}-{k}", tree))
            for tree in trees:
                rec = _summary(cold[tree], warm[tree])
                key = name if len(trees) == 1 else f"{name}@{tree}"
                record["commands"][key] = rec
                print(f"{name:8s} cold {rec['cold_median_s']:6.2f} s  warm {rec['warm_median_s']:6.2f} s"
                      f"  cold/warm {rec['ratio']:5.2f}  CPU cold {rec['cold_cpu_median_s']:6.2f} s"
                      f"  warm {rec['warm_cpu_median_s']:6.2f} s  cold/warm {rec['cpu_ratio']:5.2f}"
                      f"  (medians of {ARGS.runs}, interleaved){'' if len(trees) == 1 else '  ' + tree}",
                      flush=True)
    if ARGS.json_path:
        Path(ARGS.json_path).write_text(json.dumps(record, indent=1) + "\n")
    return 0


ARGS = None

if __name__ == "__main__":
    sys.exit(main())
