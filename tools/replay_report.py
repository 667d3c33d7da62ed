#!/usr/bin/python3
"""The "Streaming" section of docs/benchmarks.md from bench/bench_tracker's JSON
(scripts/bench_replay.sh): the Tracker replaying a real scene frame by frame beside
predict() on the same active sets, in the same run, and the issue's targets judged
(targets.toml [replay]): the bookkeeping at the median frame as a share of inference,
the per-frame p99 of update / predict.
"""
from __future__ import annotations

import argparse
import json
import sys

import report_md

BEGIN, END = "<!-- replay_report.py: begin -->", "<!-- replay_report.py: end -->"


def section(run: dict, scene: str, command: str, loadavg: str) -> str:
    b = next(x for x in run["benchmarks"] if x["name"].startswith("replay/scene"))
    ctx = run["context"]
    return "\n".join(report_md.prose(
        "replay_report", "section", b=b, t=report_md.targets("replay"), scene=scene, command=command,
        loadavg=loadavg, host=ctx.get("host_name", "?"), cpus=ctx.get("num_cpus", "?"), begin=BEGIN, end=END)) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("json", help="bench_tracker --benchmark_out output")
    p.add_argument("--scene", required=True, help="the detections file's name, for the text")
    p.add_argument("--md", required=True, help="the Markdown file to splice the section into")
    p.add_argument("--command", default="scripts/bench_replay.sh")
    p.add_argument("--loadavg", default="", help="/proc/loadavg at the start")
    a = p.parse_args(argv)
    with open(a.json) as f:
        run = json.load(f)
    report_md.splice(a.md, section(run, a.scene, a.command, a.loadavg), BEGIN, END)
    print(f"wrote the streaming section of {a.md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
