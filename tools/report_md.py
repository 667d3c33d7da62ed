"""What the report tools share: number formats, Markdown tables, sections between
markers, atomic writes, paths as generated text may show them, the project's targets
(targets.toml) and the Jinja2 prose of templates/, whose wrapped lines (a line starting
with white space continues the one above) render as one Markdown line per paragraph.
"""
from __future__ import annotations

import functools
import hashlib
import os
import re
import tomllib
from typing import Any, Iterable, Sequence

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# Roots of files kept outside the repository, named by environment variables: the
# sample CSVs, the run directories of tools/train.py, the raw datasets. The defaults
# lie in the repository (out/, ignored by git); BBOXPRED_DATA has none.
ROOT_DEFAULTS: dict[str, str | None] = {
    "BBOXPRED_SAMPLES": os.path.join(ROOT, "out", "samples"),
    "BBOXPRED_RUNS": os.path.join(ROOT, "out", "runs"),
    "BBOXPRED_DATA": None,
}
# Absolute paths of the operating system, shown as they are (e.g. LD_LIBRARY_PATH).
SYSTEM_PREFIXES = ("/usr/", "/bin/", "/sbin/", "/lib", "/etc/", "/opt/", "/dev/", "/proc/", "/sys/")


# --- numbers ---

def num(v: Any, digits: int = 4, none: str = "—", group: bool = False) -> str:
    """Fixed digits (group: a thousands separator and no decimals from 10000); `none`
    for a missing (non-numeric) value."""
    if not isinstance(v, (int, float)):
        return none
    return f"{v:,.0f}" if group and abs(v) >= 10000 else f"{v:.{digits}f}"


def pct(v: Any, digits: int = 1, none: str = "—") -> str:
    return f"{100 * v:.{digits}f} %" if isinstance(v, (int, float)) else none


def times(x: float | None) -> str:
    return f"{x:.2f}×" if x is not None else "–"


def sig(v: float) -> str:  # a standard deviation
    return f"{v:.4g}"


def span(values: Sequence[float], digits: int = 3) -> str:
    return f"{min(values):.{digits}f}–{max(values):.{digits}f}"


def ratio(num_: float | None, den: float | None) -> float | None:
    return num_ / den if num_ is not None and den else None


def step_ranges(steps: Iterable[int]) -> str:
    """[1, 2, 3, 7] -> '1-3, 7'."""
    out: list[str] = []
    for k in steps:
        if out and int(out[-1].split("-")[-1]) == k - 1:
            out[-1] = f"{out[-1].split('-')[0]}-{k}"
        else:
            out.append(str(k))
    return ", ".join(out)


# --- Markdown ---

def row(cells: Iterable[Any]) -> str:
    """A table row; an empty cell is written `| |`."""
    return "|" + "".join(f" {c} |" if str(c) else " |" for c in cells)


def table(head: Sequence[str], rows: Iterable[Sequence[Any]], align: str | None = None) -> list[str]:
    """A Markdown table. align: one letter per column, l (left) or r (right), written
    `| --- | ---: |`; None: the compact `|---|---|` rule of docs/benchmarks.md."""
    rule = ("|" + "---|" * len(head) if align is None
            else "| " + " | ".join("---:" if a == "r" else "---" for a in align) + " |")
    return [row(head), rule] + [row(r) for r in rows]


def status(met: bool | None) -> str:
    """A target's verdict as the reports print it."""
    return {True: "met", False: "**not met**", None: "not measured"}[met]


def replace_block(text: list[str], block: list[str], begin: str, end: str, at: int | None = None) -> list[str]:
    """text (lines) with the lines from `begin` to `end` replaced by block; without them,
    block inserted before line `at` and a blank line, or (no `at`) appended after one."""
    if begin in text and end in text:
        i, j = text.index(begin), text.index(end)
        return text[:i] + block + text[j + 1:]
    if at is None:
        return text + [""] + block
    return text[:at] + block + [""] + text[at:]


def first_line(text: list[str], prefix: str) -> int:
    """The index of the first line starting with prefix, else len(text)."""
    return next((i for i, line in enumerate(text) if line.startswith(prefix)), len(text))


def read_lines(path: str) -> list[str]:
    with open(path) as f:
        return f.read().rstrip("\n").split("\n")


def write_lines_atomic(path: str, lines: list[str]) -> None:
    write_atomic(path, "\n".join(lines).rstrip("\n") + "\n")


def write_atomic(path: str, text: str) -> None:
    """Writes through a temporary name, so no half-written file is seen."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def splice(path: str, section: str, begin: str, end: str) -> None:
    """Replaces the section between `begin` and `end` in `path` (or appends it), atomically."""
    text = open(path).read() if os.path.exists(path) else ""
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end) + "\n?", re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: section, text)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    write_atomic(path, text)


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend: the reports run without a display."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig: Any, path: str, dpi: int) -> None:
    """Lays out, writes (PNG, through a temporary name, its directory made) and closes a figure."""
    import matplotlib.pyplot as plt
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.tight_layout()
    tmp = f"{path}.tmp{os.getpid()}"
    fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    os.replace(tmp, path)


def finish_figure(fig: Any, axes: Sequence[Any], xlabel: str, title: str, path: str, dpi: int,
                  labels: Iterable[tuple[str | None, str]] = (), **legend: Any) -> None:
    """Gives the axes their (title, y label) pairs, every one the x label, a grid and a
    legend, then titles and saves the figure (save_figure)."""
    for ax, (ax_title, ylabel) in zip(axes, labels):
        if ax_title is not None:
            ax.set_title(ax_title)
        ax.set_ylabel(ylabel)
    for ax in axes:
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        ax.legend(**legend)
    fig.suptitle(title)
    save_figure(fig, path, dpi=dpi)


def same_file(a: str, b: str) -> bool:
    """Whether a and b are one file (device and inode: a symlink or hard link too);
    False when either does not exist, as nothing can then be overwritten."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


# --- paths as generated text shows them: never an absolute path of this machine ---

def root_dir(var: str) -> str | None:
    return os.environ.get(var) or ROOT_DEFAULTS[var]


def under(path: str, root: str) -> bool:
    root = os.path.normpath(os.path.abspath(root))
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


def shown_path(path: str) -> str:
    """Relative to the repository, `$VARIABLE/rest` under a root variable's directory,
    a system path as it is, any other absolute path as `…/<file name>`."""
    if not path or not os.path.isabs(path):
        return path
    p = os.path.normpath(path)
    if under(p, ROOT):
        return os.path.relpath(p, ROOT)
    for var in ROOT_DEFAULTS:
        root = root_dir(var)
        if root and under(p, root):
            rest = os.path.relpath(p, os.path.abspath(root))
            return f"${var}" if rest == "." else f"${var}/{rest}"
    if p.startswith(SYSTEM_PREFIXES):
        return p
    return "…/" + os.path.basename(p)


def shown_command(command: str) -> str:
    """A command line with shown_path() applied to every word that is an absolute path
    (or NAME=absolute path); words are split at single spaces, as they were joined."""
    words = []
    for w in command.split(" "):
        name, eq, value = w.partition("=")
        if eq and not os.path.isabs(w) and os.path.isabs(value):
            words.append(f"{name}={shown_path(value)}")
        else:
            words.append(shown_path(w))
    return " ".join(words)


# --- the project's targets and the templates' prose ---

TARGETS = os.path.join(HERE, "targets.toml")


@functools.lru_cache(maxsize=None)
def _targets(path: str) -> dict[str, Any]:
    with open(path, "rb") as f:
        return tomllib.load(f)


def targets(section: str) -> dict[str, Any]:
    """One table of targets.toml (BBOXPRED_TARGETS names another file: for tests)."""
    return _targets(os.environ.get("BBOXPRED_TARGETS") or TARGETS)[section]


KEEP = "\x01"  # starts the lines block() inserts: data, never joined as prose


def block(lines: Iterable[str]) -> str:
    """Lines (a table, a list) for a template, kept as they are by unwrap()."""
    return "\n".join(KEEP + line for line in lines)


def unwrap(text: str) -> list[str]:
    """Rendered template text -> lines: a line starting with white space continues the one above."""
    out: list[str] = []
    for line in text.strip("\n").split("\n"):
        if line.startswith(KEEP):
            out.append(line[1:])
        elif line[:1] in (" ", "\t") and out:
            out[-1] += " " + line.strip()
        else:
            out.append(line)
    return out


@functools.lru_cache(maxsize=None)
def _template(name: str) -> Any:
    import jinja2
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(os.path.join(HERE, "templates")), trim_blocks=True,
                             undefined=jinja2.StrictUndefined, autoescape=False)
    env.filters.update(num=num, pct=pct, times=times, sig=sig, span=span, fmt=format)
    env.globals.update(block=block)
    return env.get_template(name).module


def prose(template: str, block: str, **values: Any) -> list[str]:
    """The lines of macro `block` of templates/<template>.md.j2, rendered with values."""
    return unwrap(str(getattr(_template(template + ".md.j2"), block)(**values)))


def paragraph(template: str, block: str, **values: Any) -> str:
    """One paragraph: a macro that renders to a single line."""
    lines = prose(template, block, **values)
    if len(lines) != 1:
        raise ValueError(f"{template}.{block}: {len(lines)} lines, one paragraph expected")
    return lines[0]
