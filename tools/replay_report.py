#!/usr/bin/python3
"""The "Streaming" section of docs/benchmarks.md from bench/bench_tracker's JSON
(scripts/bench_replay.sh): the Tracker replaying a real scene frame by frame beside
predict() on the same active sets, in the same run, and the issue's targets judged:
the bookkeeping at most 5 % of inference at the median frame, the per-frame p99 of
update / predict at most 1.3.
"""
from __future__ import annotations

import argparse
import json
import sys

import report_md

BEGIN, END = "<!-- replay_report.py: begin -->", "<!-- replay_report.py: end -->"
BOOKKEEPING_TARGET, RATIO_TARGET = 0.05, 1.3


def verdict(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def section(run: dict, scene: str, command: str, loadavg: str) -> str:
    b = next(x for x in run["benchmarks"] if x["name"].startswith("replay/scene"))
    ctx = run["context"]
    lines = [BEGIN, "## Streaming: `Tracker` on a real scene", "",
             f"`{scene}` replayed frame by frame through `bboxpred::Tracker` (the shipped ETH/UCY model, H = 512, "
             f"float, one thread), {int(b['frames'])} frames at {b['stream_rate_hz']:g} Hz, "
             f"{int(b['iterations'])} passes; after each `update()`, `predict()` on the same histories "
             "(`TrackerFrame::observed()`) with its own workspace. Over the frames with a prediction:", "",
             "| | p50 | p99 |", "| --- | ---: | ---: |",
             f"| `Tracker::update` (µs) | {b['update_p50_us']:.0f} | {b['update_p99_us']:.0f} |",
             f"| `predict` on the same batch (µs) | {b['predict_p50_us']:.0f} | {b['predict_p99_us']:.0f} |", "",
             f"- Bookkeeping, (update − predict) / predict at the median frame: {100 * b['bookkeeping_p50']:.2f} % "
             f"(target ≤ {100 * BOOKKEEPING_TARGET:.0f} %: {verdict(b['bookkeeping_p50'] <= BOOKKEEPING_TARGET)}).",
             f"- update / predict per frame, 99th percentile: {b['ratio_p99']:.2f} "
             f"(target ≤ {RATIO_TARGET}: {verdict(b['ratio_p99'] <= RATIO_TARGET)}).",
             f"- {b['frames_per_s']:.1f} frames per second, {b['frames_per_s'] / b['stream_rate_hz']:.0f}x the "
             f"scene's real rate of {b['stream_rate_hz']:g} Hz.", "",
             f"Host: {ctx.get('host_name', '?')}, {ctx.get('num_cpus', '?')} CPUs; load average at the start: "
             f"{loadavg or '?'}. Command: `{command}`.", END]
    return "\n".join(lines) + "\n"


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
