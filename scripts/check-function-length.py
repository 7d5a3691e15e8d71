#!/usr/bin/env python3
"""The function-length check: no library function over 80 lines without a reason.

Lists the functions of every C++ source under src/ and python/ (tests, *_test.cc,
excluded: a test case is a scenario read top to bottom) with universal-ctags,
which gives each function's first and last line, and fails on a function longer
than --max-lines whose comment block just above does not hold a line starting
"Long:" that says why it stays whole. Prints one line per offender
(file:line: name, N lines) and exits 1 if there is any.
"""
import argparse
import pathlib
import subprocess
import sys


def functions(root: pathlib.Path, paths):
    out = subprocess.run(
        ["ctags", "-x", "--_xformat=%n %e %F %N", "--kinds-C++=f", "--fields=+e",
         "--languages=C++", "-R", *paths],
        cwd=root, check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        start, end, file, name = line.split(" ", 3)
        if file.endswith("_test.cc") or end == "-":
            continue
        yield file, int(start), int(end), name


def has_reason(lines, start):
    """A "Long:" line in the comment block right above line `start` (1-based)."""
    i = start - 2
    while i >= 0 and (lines[i].lstrip().startswith("//") or lines[i].lstrip().startswith("template")):
        if lines[i].lstrip().lstrip("/").strip().startswith("Long:"):
            return True
        i -= 1
    return False


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=pathlib.Path(__file__).resolve().parent.parent,
                        type=pathlib.Path)
    parser.add_argument("--max-lines", type=int, default=80)
    parser.add_argument("paths", nargs="*", default=["src", "python"])
    args = parser.parse_args()
    bad = []
    cache = {}
    for file, start, end, name in functions(args.root, args.paths):
        n = end - start + 1
        if n <= args.max_lines:
            continue
        lines = cache.setdefault(file, (args.root / file).read_text().splitlines())
        if not has_reason(lines, start):
            bad.append(f"{file}:{start}: {name}, {n} lines (over {args.max_lines}: split it, "
                       "or say why not in a '// Long:' comment above it)")
    for b in bad:
        print(b)
    if bad:
        sys.exit(1)
    print(f"check-function-length: no function over {args.max_lines} lines without a reason")


if __name__ == "__main__":
    main()
