#!/usr/bin/env python3
"""Fails when a function of include/bboxpred is longer than the limit (80 lines).

A reader should see a whole function on a screen. A function is a brace block whose
opening brace follows a parameter list (`) {`, `) const {`, `) -> T {` ...) outside
another function; control statements and lambdas inside a function count as part of it.
Comments and string literals are blanked first, so their braces do not count.
usage: check_function_length.py [--limit N] [ROOT]
"""
import argparse
import pathlib
import re
import sys

CONTROL = re.compile(r"\b(if|for|while|switch|catch|do|else|try)\s*(\(.*\))?\s*$", re.S)
SIGNATURE = re.compile(r"\)\s*(const|noexcept|override|final|mutable|&|&&|->\s*[\w:<>,\s*&]+|\s)*$", re.S)


def blank(text):
    """Comments and string / char literals replaced by spaces, newlines kept."""
    pattern = re.compile(r'//[^\n]*|/\*.*?\*/|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'', re.S)
    return pattern.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)


def functions(text):
    """(name, first line, line count) of each outermost function body."""
    code = blank(text)
    stack = []  # (is function, start offset)
    depth_in_function = 0
    last_stop = 0
    for i, c in enumerate(code):
        if c in ";{}":
            head = code[last_stop:i]
            last_stop = i + 1
        if c == "{":
            is_fn = depth_in_function == 0 and SIGNATURE.search(head) and not CONTROL.search(head.strip())
            is_fn = bool(is_fn) and not re.search(r"\]\s*\([^()]*\)[^()]*$", head)  # a lambda
            stack.append((is_fn, i, head))
            depth_in_function += bool(is_fn) or depth_in_function > 0
        elif c == "}" and stack:
            is_fn, start, head = stack.pop()
            if depth_in_function:
                depth_in_function -= 1
            if is_fn:
                first = code.count("\n", 0, start) + 1
                last = code.count("\n", 0, i) + 1
                name = re.findall(r"([~\w:]+)\s*\(", head)
                yield (name[0] if name else "?"), first, last - first + 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=80)
    ap.add_argument("root", nargs="?", default=str(pathlib.Path(__file__).resolve().parent.parent / "include"))
    args = ap.parse_args()
    long = []
    for path in sorted(pathlib.Path(args.root).rglob("*.hpp")):
        for name, line, count in functions(path.read_text()):
            if count > args.limit:
                long.append(f"{path}:{line}: {name}: {count} lines (limit {args.limit})")
    print("\n".join(long) if long else f"every function of {args.root} is at most {args.limit} lines")
    return 1 if long else 0


if __name__ == "__main__":
    sys.exit(main())
