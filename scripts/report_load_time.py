"""Time a report page in headless chromium: bytes on disk, and seconds to load and screenshot.

    python scripts/report_load_time.py OUT/index.html [--runs 3] [--chromium /usr/bin/chromium]

The report folder is copied to a temporary folder (so the page is also checked to work from a
copy: relative links only), a one-line script is added to the copy's page that logs, at the
window's load event, ``performance.now()`` (ms since navigation start) and how many images
decoded. Each run starts chromium with a fresh profile and takes a 1200 x 2000 screenshot:
``wall_s`` is the whole command (browser start included), ``load_ms`` the page's own load,
``cpu_s`` the CPU time of chromium and all its processes (user + sys; on a busy machine the
wall times grow with the other jobs, the CPU time much less). ``--baseline`` times a trivial
page the same way (what the browser's start costs). Prints one JSON object (medians over the
runs, and every run).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROBE = ("<script>addEventListener('load',function(){var i=document.images,n=0;"
         "for(var k=0;k<i.length;k++){if(i[k].complete&&i[k].naturalWidth>0)n++;}"
         "console.log('MESHTOOL_LOAD '+performance.now().toFixed(1)+' '+n+'/'+i.length);});"
         "</script>")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0", "--window-size=1200,2000", "--hide-scrollbars"]


def folder_bytes(folder: Path) -> dict:
    files = [p for p in folder.rglob("*") if p.is_file()]
    return {"files": len(files), "bytes": sum(p.stat().st_size for p in files),
            "by_name": {str(p.relative_to(folder)): p.stat().st_size for p in files
                        if p.parent == folder}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("page", type=Path, help="the report's index.html")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per run")
    ap.add_argument("--baseline", action="store_true", help="time a trivial page instead")
    a = ap.parse_args(argv)
    src = a.page.resolve().parent
    result = {"page": str(a.page), "chromium": a.chromium, **folder_bytes(src), "runs": []}
    with tempfile.TemporaryDirectory(prefix="meshtool-load-") as tmp:
        copy = Path(tmp) / "report"
        shutil.copytree(src, copy)
        page = copy / a.page.name
        if a.baseline:
            page.write_text("<!DOCTYPE html><html><body><p>x</p></body></html>")
        text = page.read_text(encoding="utf-8")
        page.write_text(text.replace("</body>", PROBE + "</body>", 1), encoding="utf-8")
        for run in range(a.runs):
            prof = Path(tmp) / f"profile{run}"
            cmd = [a.chromium, *FLAGS, f"--user-data-dir={prof}",
                   f"--screenshot={Path(tmp) / 'shot.png'}", page.as_uri()]
            t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=a.timeout)
            wall = time.perf_counter() - t0
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
            m = re.search(r"MESHTOOL_LOAD ([0-9.]+) ([0-9]+)/([0-9]+)", proc.stderr)
            result["runs"].append({"wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                                   "rc": proc.returncode,
                                   "load_ms": float(m.group(1)) if m else None,
                                   "images": f"{m.group(2)}/{m.group(3)}" if m else None})
    ok = [r for r in result["runs"] if r["load_ms"] is not None]
    if ok:
        result["median_wall_s"] = statistics.median(r["wall_s"] for r in ok)
        result["median_load_ms"] = statistics.median(r["load_ms"] for r in ok)
        result["median_cpu_s"] = statistics.median(r["cpu_s"] for r in ok)
    result["load_average"] = os.getloadavg()[0]
    print(json.dumps(result, indent=1))
    return 0 if ok and len(ok) == len(result["runs"]) else 1


if __name__ == "__main__":
    sys.exit(main())
