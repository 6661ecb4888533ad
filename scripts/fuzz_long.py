#!/usr/bin/env python
"""The long fuzz run (issue 7): many mutated PLY, OBJ, STL, OFF, GLB and glTF files through
load, criteria, flags, bake and save. Nothing but a MeshtoolError may come out, no case may
run longer than a bound, and no case may crash the process.

Cases run in worker processes (``--workers``); each worker runs cases in-process with a
SIGALRM bound and a faulthandler watchdog (a hang inside C code kills the worker with a
traceback), and records the case it is on, so that a crash (segfault) or a hang is reported
with the seed file and the mutation that caused it, and the run goes on with the next case.

    python scripts/fuzz_long.py --cases 20000 --workers 2
    python scripts/fuzz_long.py --minutes 10 --record docs/robustness.md

``--record`` writes the number of cases tried and the outcome counts into the marked block of
docs/robustness.md. Failing inputs are kept under ``--failures`` (default ./fuzz-failures).

``--properties`` instead runs the property tests (every hypothesis test of ``tests/`` but the
reader fuzzing above, which this script covers with its own cases) with the random ``fuzz``
hypothesis profile (tests/conftest.py): ``--runs`` pytest runs, each with its own hypothesis
seed (``--seed`` + run number, printed, so a failing run can be repeated) and ``--examples``
examples per test. CI runs the same tests derandomized (the ``ci`` profile):

    python scripts/fuzz_long.py --properties --runs 20 --examples 2000 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]   # meshtool; hardcases (seeds, mutate, run_case)

BEGIN, END = "<!-- fuzz-long:begin -->", "<!-- fuzz-long:end -->"


def random_ops(rng, size: int):
    """1 to 4 random mutations of a file of ``size`` bytes (the CI test's distribution)."""
    ops = []
    # half of the cases only flip or set bytes (the file keeps its size, so readers get further
    # and the bake and save part runs more often); the other half uses every kind
    kinds = ["flip", "set"] if rng.random() < 0.5 else ["flip", "set", "truncate", "dup", "drop",
                                                        "insert"]
    for _ in range(int(rng.integers(1, 5))):
        kind = rng.choice(kinds)
        pos = int(rng.integers(0, max(size, 1)))
        if kind == "flip":
            ops.append(("flip", pos, int(rng.integers(0, 8))))
        elif kind == "set":
            ops.append(("set", pos, int(rng.choice([0, 0xFF, 0x7F, 0x80, 45, 57]))))
        elif kind == "truncate":
            ops.append(("truncate", pos))
        elif kind == "dup":
            ops.append(("dup", pos, int(rng.integers(1, 65)), int(rng.integers(0, max(size, 1)))))
        elif kind == "drop":
            ops.append(("drop", pos, int(rng.integers(1, 65))))
        else:
            ops.append(("insert", pos, bytes(rng.integers(0, 256, int(rng.integers(1, 9)),
                                                          dtype="u1"))))
    return ops


def worker(args) -> int:
    """Run cases ``start .. start+count`` of seed ``args.seed``; one JSON line per case."""
    import faulthandler

    import numpy as np

    import hardcases as hc

    seeds = hc.fuzz_seeds()
    keys = sorted(seeds)
    work = Path(tempfile.mkdtemp(prefix="meshtool-fuzz-"))
    bake_dir = work / "baked"
    bake_dir.mkdir()
    status = open(args.status, "w", buffering=1)
    # warm-up: the first call of each compiled kernel in a fresh process loads or compiles it
    # (seconds, more on a loaded machine); that is not a hang, so it happens before the clock
    for key in keys:
        name, data, extra = seeds[key]
        sub = work / f"warm-{key}"
        sub.mkdir()
        for other, b in extra.items():
            (sub / other).write_bytes(b)
        hc.run_case(hc.write(sub, name, data), seconds=600, bake_dir=bake_dir if args.bake else None)
    for case in range(args.start, args.start + args.count):
        rng = np.random.default_rng([args.seed, case])
        key = keys[case % len(keys)]
        name, data, extra = seeds[key]
        ops = random_ops(rng, len(data))
        sub = work / f"c{case}"
        sub.mkdir()
        for other, b in extra.items():
            (sub / other).write_bytes(b)
        path = hc.write(sub, name, hc.mutate(data, ops))
        status.write(json.dumps({"case": case, "key": key, "ops": repr(ops)}) + "\n")
        faulthandler.dump_traceback_later(args.bound * 3, exit=True)
        try:
            got = hc.run_case(path, seconds=args.bound, bake_dir=bake_dir if args.bake else None)
        except hc.Hang as exc:
            got = f"HANG: {exc}"
        except BaseException as exc:   # the fuzzer's finding: anything but a MeshtoolError
            got = f"FAIL: {type(exc).__name__}: {exc}"[:500]
        finally:
            faulthandler.cancel_dump_traceback_later()
        print(json.dumps({"case": case, "key": key, "result": got}), flush=True)
        wrapped = "[" in got and got.endswith("]")   # a library exception behind a catch-all
        if got.startswith(("HANG", "FAIL")) or wrapped:
            keep = Path(args.failures) / (f"{'wrapped_' if wrapped else ''}case{case}_{key}")
            keep.mkdir(parents=True, exist_ok=True)
            for p in sub.iterdir():
                (keep / p.name).write_bytes(p.read_bytes())
            (keep / "ops.txt").write_text(repr(ops) + "\n" + got + "\n")
        for p in sub.iterdir():
            p.unlink()
        sub.rmdir()
        for p in bake_dir.iterdir():
            p.unlink()
    return 0


def run(args) -> dict:
    t0 = time.monotonic()
    deadline = t0 + 60 * args.minutes if args.minutes else None
    total = args.cases if args.cases else 10**12
    next_case, tried = 0, 0
    results = Counter()
    findings = []
    chunk = 1000
    running = {}

    def worker_cmd(start, count, status):
        return [sys.executable, __file__, "--worker", "--seed", str(args.seed), "--start",
                str(start), "--count", str(count), "--status", status, "--bound", str(args.bound),
                "--failures", str(args.failures)] + ([] if args.bake else ["--no-bake"])

    def launch():
        nonlocal next_case
        if next_case >= total or (deadline and time.monotonic() > deadline):
            return False
        start, count = next_case, min(chunk, total - next_case)
        next_case += count
        status = tempfile.NamedTemporaryFile(prefix="fuzz-status-", delete=False).name
        proc = subprocess.Popen(worker_cmd(start, count, status), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        running[proc] = (start, count, status)
        return True

    for _ in range(args.workers):
        launch()
    while running:
        for proc in list(running):
            if proc.poll() is None:
                continue
            start, count, status = running.pop(proc)
            out, err = proc.communicate()
            done = set()
            for line in out.splitlines():
                try:
                    rec = json.loads(line)
                except ValueError:
                    continue
                done.add(rec["case"])
                tried += 1
                res = rec["result"]
                results["ok" if res == "ok" else res.split(":")[0] if ":" in res else res] += 1
                if res.startswith(("HANG", "FAIL")):
                    findings.append(rec)
            if proc.returncode != 0:          # crashed or killed by the watchdog
                last = Path(status).read_text().splitlines()[-1:] if Path(status).exists() else []
                rec = json.loads(last[0]) if last else {"case": start}
                tried += 1
                results["CRASH"] += 1
                findings.append({**rec, "result": f"CRASH (exit {proc.returncode})",
                                 "stderr": err[-2000:]})
                resume = rec["case"] + 1
                if resume < start + count:    # the rest of the chunk goes on
                    rest = (resume, start + count - resume)
                    status2 = tempfile.NamedTemporaryFile(prefix="fuzz-status-", delete=False).name
                    p2 = subprocess.Popen(worker_cmd(rest[0], rest[1], status2), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True)
                    running[p2] = (rest[0], rest[1], status2)
            os.unlink(status)
            launch()
        time.sleep(0.05)
    return {"cases": tried, "outcomes": dict(sorted(results.items())), "findings": findings,
            "seconds": round(time.monotonic() - t0, 1), "seed": args.seed, "bake": args.bake,
            "bound_s": args.bound, "workers": args.workers}


def record(doc_path: Path, summary: dict) -> None:
    text = doc_path.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{doc_path}: no {BEGIN} ... {END} block to record into")
    oc = ", ".join(f"{k}: {v}" for k, v in summary["outcomes"].items())
    block = (f"{BEGIN}\nLast long run: **{summary['cases']:,} cases** in {summary['seconds']:.0f} s "
             f"(seed {summary['seed']}, {summary['workers']} workers, bound {summary['bound_s']} s "
             f"per case, bake {'on' if summary['bake'] else 'off'}; "
             f"`python scripts/fuzz_long.py`). Outcomes: {oc}. "
             f"Findings (anything but a MeshtoolError, a hang or a crash): "
             f"{len(summary['findings'])}.\n{END}")
    a, b = text.index(BEGIN), text.index(END) + len(END)
    doc_path.write_text(text[:a] + block + text[b:])


def run_properties(args) -> dict:
    """``--runs`` pytest runs of the property tests with the random ``fuzz`` profile; returns
    ``{"runs", "failed_runs", "seeds", "examples_per_test", "tests", "seconds"}``."""
    t0 = time.monotonic()
    env = dict(os.environ, MESHTOOL_FUZZ_EXAMPLES=str(args.examples),
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    failed, seeds, n_tests = [], [], 0
    for run in range(args.runs):
        seed = args.seed + run
        seeds.append(seed)
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "hypothesis",
               "--hypothesis-profile=fuzz", f"--hypothesis-seed={seed}",
               "--ignore", str(ROOT / "tests" / "test_fuzz_readers.py"), str(ROOT / "tests")]
        if args.workers > 1:
            cmd[3:3] = ["-n", str(args.workers)]
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        tail = proc.stdout.strip().splitlines()[-1:] or [""]
        print(f"run {run + 1}/{args.runs} (hypothesis seed {seed}): {tail[0]}", flush=True)
        m = re.search(r"(\d+) passed", tail[0])
        n_tests = max(n_tests, int(m.group(1)) if m else 0)
        if proc.returncode != 0:
            failed.append({"seed": seed, "returncode": proc.returncode,
                           "output": proc.stdout[-4000:] + proc.stderr[-2000:]})
    return {"runs": args.runs, "failed_runs": failed, "seeds": seeds,
            "examples_per_test": args.examples, "tests": n_tests,
            "seconds": round(time.monotonic() - t0, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Long fuzz run of meshtool's readers and bake.")
    ap.add_argument("--cases", type=int, default=None, help="number of cases (default 5000)")
    ap.add_argument("--minutes", type=float, default=None, help="stop launching after this")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) // 2))
    ap.add_argument("--bound", type=float, default=10.0, help="seconds per case before a hang")
    ap.add_argument("--no-bake", dest="bake", action="store_false",
                    help="skip the bake + save part of each case")
    ap.add_argument("--failures", type=Path, default=Path("fuzz-failures"))
    ap.add_argument("--record", type=Path, default=None, help="docs/robustness.md to update")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--properties", action="store_true",
                    help="run the property tests with the random fuzz profile instead")
    ap.add_argument("--runs", type=int, default=10, help="with --properties: pytest runs")
    ap.add_argument("--examples", type=int, default=2000,
                    help="with --properties: examples per property test and run")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--start", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--count", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--status", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)
    if args.properties:
        summary = run_properties(args)
        print(json.dumps({k: v for k, v in summary.items() if k != "failed_runs"}, indent=1))
        for f in summary["failed_runs"]:
            print(f"failed run, hypothesis seed {f['seed']}:\n{f['output']}")
        if args.json:
            args.json.write_text(json.dumps(summary, indent=1) + "\n")
        return 1 if summary["failed_runs"] else 0
    if args.cases is None and args.minutes is None:
        args.cases = 5000
    summary = run(args)
    print(json.dumps({k: v for k, v in summary.items() if k != "findings"}, indent=1))
    for f in summary["findings"][:20]:
        print("finding:", json.dumps(f)[:600])
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
    if args.record:
        record(args.record, summary)
    return 1 if summary["findings"] else 0


if __name__ == "__main__":
    sys.exit(main())
