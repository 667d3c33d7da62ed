"""Markdown helpers shared by the report tools (bench_python.py, replay_report.py)."""
from __future__ import annotations

import os
import re


def splice(path: str, section: str, begin: str, end: str) -> None:
    """Replaces the section between `begin` and `end` in `path` (or appends it), atomically."""
    text = open(path).read() if os.path.exists(path) else ""
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end) + "\n?", re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: section, text)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)
