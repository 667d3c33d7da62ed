#!/usr/bin/python3
"""Times bboxpred.distributed with 1 and 2 local workers beside `bboxpred evaluate` on
the same tracks CSV and model, in one run, and writes the "Scaling" section of
docs/distributed.md between its markers.

    PYTHONPATH=<build>/python /usr/bin/python3 tools/bench_distributed.py --cli build/cli/bboxpred \
        --weights weights/pvlstm_ethucy_8x12.safetensors [--tracks 20000] [--repeat 3] [--md docs/distributed.md]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report_md  # noqa: E402

BEGIN, END = "<!-- bench_distributed: begin -->", "<!-- bench_distributed: end -->"


def best(repeat: int, run) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cli", required=True, help="the bboxpred command line")
    p.add_argument("--weights", required=True)
    p.add_argument("--tracks", type=int, default=20000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--md", help="the markdown file whose section to write")
    a = p.parse_args()
    from dask.distributed import Client, LocalCluster

    import bboxpred.distributed as bd

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as tmp:
        csv = os.path.join(tmp, "tracks.csv")
        subprocess.run([sys.executable, os.path.join(root, "tools", "make_tracks.py"), csv, "--tracks", str(a.tracks)],
                       check=True)
        cli = best(a.repeat, lambda: subprocess.run([a.cli, "evaluate", "--input", csv, "--weights", a.weights,
                                                     "--json"], check=True, capture_output=True))
        rows = [("`bboxpred evaluate`", 1, cli, None)]
        for workers in (1, 2):
            start = time.perf_counter()
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
            startup = time.perf_counter() - start
            try:
                per_task = -(-a.tracks // (4 * workers))
                t = best(a.repeat, lambda: bd.evaluate_csv(csv, weights=a.weights, scheduler=client,
                                                           rows_per_task=per_task))
            finally:
                client.close()
                cluster.close()
            rows.append((f"`bboxpred.distributed`, {workers} worker{'s' if workers > 1 else ''}", workers, t, startup))
    load = open("/proc/loadavg").read().split()[0] if os.path.exists("/proc/loadavg") else "?"
    lines = [BEGIN, "## Scaling", "",
             f"Measured by `tools/bench_distributed.py` ({a.tracks} synthetic 3D tracks of tools/make_tracks.py, "
             f"`{os.path.basename(a.weights)}` in float, best of {a.repeat}; {os.cpu_count()} cores, load average "
             f"{load} at the end). Rows per second of the whole evaluation; the cluster's start is apart.", "",
             "| run | workers | seconds | rows / s | vs the CLI | cluster start, s |", "| --- | --- | --- | --- | --- | --- |"]
    for name, workers, t, startup in rows:
        lines.append(f"| {name} | {workers} | {t:.2f} | {a.tracks / t:,.0f} | {cli / t:.2f}x | "
                     f"{'' if startup is None else f'{startup:.1f}'} |")
    lines += ["", "Each task loads the model from its path (with its self-test) and passes over the rows "
              "before its range, which a single process does once; the driver also reads row 0, loads the model "
              "and counts the rows before the tasks run.", END, ""]
    section = "\n".join(lines)
    print(section)
    if a.md:
        report_md.splice(a.md, section, BEGIN, END)
    return 0


if __name__ == "__main__":
    sys.exit(main())
