"""Interrupt many parallel batches with Ctrl-C (SIGINT to the process group) and count the
runs that did not end cleanly: exit 130, "aborted" alone on stderr, complete outputs only and
no temporary file. The stress check behind tests/test_crash_safety.py::test_ctrl_c_stops_cleanly
(which once failed about one run in 25: a worker interrupted inside llvmlite).

    python scripts/stress_interrupt.py [RUNS] [--jobs N]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import hardcases as hc  # noqa: E402  (the test suite's mesh generators)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=int, nargs="?", default=20)
    ap.add_argument("--jobs", default="2")
    args = ap.parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix="meshtool-interrupt-"))
    try:
        src = root / "in"
        for k in range(24):
            v, f, n = hc.base_mesh(100 + k, curvature=0.2 + 0.05 * k)
            hc.write(src, f"mesh{k:02d}.ply", hc.ply_binary(v, f, n if k % 2 else None))
        bad = 0
        for run in range(args.runs):
            out = root / "out"
            shutil.rmtree(out, ignore_errors=True)
            p = subprocess.Popen([sys.executable, "-m", "meshtool", "bake", str(src), "-o",
                                  str(out), "--jobs", args.jobs, "--quiet"], cwd=REPO,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                 start_new_session=True)
            while p.poll() is None and not (out.exists() and any(out.glob("*.ply"))):
                time.sleep(0.01)
            if p.poll() is not None:
                print(f"run {run}: finished before Ctrl-C")
                bad += 1
                continue
            os.killpg(p.pid, signal.SIGINT)
            err = p.communicate(timeout=120)[1]
            outs = list(out.glob("*.ply"))
            temps = [q.name for q in out.iterdir() if q.name.endswith(".meshtool-tmp")]
            if p.returncode != 130 or err.strip() != "aborted" or not 0 < len(outs) < 24 or temps:
                bad += 1
                print(f"run {run}: exit {p.returncode}, {len(outs)} outputs, temps {temps}\n{err}")
        print(f"{args.runs} interrupted batches (--jobs {args.jobs}): {bad} not clean")
        return 1 if bad else 0
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
