"""Peak memory of ``drake-grasp generate`` against n: chunked sampling vs one chunk of all n.

Each run is the command line in a fresh process (``drake-grasp generate cgdf --object bar
--n N``, the shipped small checkpoint, ``--no-progress``), and its peak resident set size is the
kernel's ``ru_maxrss`` of that child (``os.wait4``), so nothing of one run stays in the next.
Two paths for each n:

- the default chunk (``--chunk`` left out): memory should stay at one chunk's whatever n;
- ``--chunk N`` (one chunk holding every chain: the reference, what ``generate`` did before
  issue 24 item 15, when memory grew with n).

Printed: peak RSS (MB) and wall time (s) per run, the ratio of the reference's peak to the
chunked one's at each n, and the growth of each path's peak from the smallest to the largest n.
Runs are interleaved (chunked, reference) per n; ``--repeats`` gives medians.

Usage: python benchmarks/bench_generate_memory.py [--n 256 1024 4096] [--repeats 1]
       [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DRAKE_GRASP = Path(sys.executable).with_name("drake-grasp")


def peak_rss_of_run(n: int, chunk: int | None, out_folder: Path) -> tuple[float, float]:
    """(peak RSS in MB, wall seconds) of one ``generate`` process sampling n CGDF grasps."""
    out = out_folder / f"cgdf_n{n}_chunk{chunk or 'default'}.h5"
    argv = [str(DRAKE_GRASP), "generate", "cgdf", "--object", "bar", "--n", str(n)]
    argv += ["--out", str(out), "--overwrite", "--no-progress", "--threads", "1"]
    if chunk is not None:
        argv += ["--chunk", str(chunk)]
    start = time.perf_counter()
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - start
    stderr = process.stderr.read().decode()
    process.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(argv)} failed:\n{stderr}")
    # Linux reports ru_maxrss in KiB.
    return usage.ru_maxrss / 1024.0, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[256, 1024, 4096])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    rows = {}
    with tempfile.TemporaryDirectory() as folder:
        for n in args.n:
            runs = {"chunked": [], "reference": []}
            for _ in range(args.repeats):
                runs["chunked"].append(peak_rss_of_run(n, None, Path(folder)))
                runs["reference"].append(peak_rss_of_run(n, n, Path(folder)))
            rows[n] = {
                path: {
                    "peak_mb": statistics.median(r[0] for r in values),
                    "seconds": statistics.median(r[1] for r in values),
                }
                for path, values in runs.items()
            }
    print("| n | chunked peak (MB) | chunked (s) | one chunk of n (MB) | one chunk (s) | ratio |")
    print("|---|---|---|---|---|---|")
    for n, row in rows.items():
        chunked, reference = row["chunked"], row["reference"]
        ratio = reference["peak_mb"] / chunked["peak_mb"]
        print(
            f"| {n} | {chunked['peak_mb']:.0f} | {chunked['seconds']:.1f} | "
            f"{reference['peak_mb']:.0f} | {reference['seconds']:.1f} | {ratio:.2f}x |"
        )
    smallest, largest = min(rows), max(rows)
    for path in ("chunked", "reference"):
        growth = rows[largest][path]["peak_mb"] - rows[smallest][path]["peak_mb"]
        print(f"{path}: peak grows by {growth:.0f} MB from n = {smallest} to n = {largest}")
    print(f"load at the end {os.getloadavg()[0]:.1f}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
