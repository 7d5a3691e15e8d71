#!/usr/bin/env python3
"""The layering test: includes and CMake links against docs/architecture.md.

Reads the ```layers block of docs/architecture.md (a layer per line with the layers it
uses directly; `internal HEADER: LAYERS` lines), then checks every library source
under src/cwp/<layer>/ (tests excluded):
  - an include of "cwp/<other>/..." needs <other> in the layer's closure;
  - an internal header is included only by its own layer or the listed ones;
  - target_link_libraries(cwp_<layer> ...) names only cwp_ targets in the closure;
and that tests include no app header outside app. Prints one line per violation
(file:line: what) and exits 1 if there is any, 2 if the block itself is broken.
"""
import argparse
import pathlib
import re
import sys

INCLUDE = re.compile(r'^\s*#\s*include\s+"cwp/([a-z_]+)/([^"]+)"')
LINK = re.compile(r"target_link_libraries\(\s*cwp_([a-z_]+)\b([^)]*)\)", re.S)


def read_layers(doc: pathlib.Path):
    text = doc.read_text()
    m = re.search(r"```layers\n(.*?)```", text, re.S)
    if not m:
        sys.exit(f"check-layers: error: {doc} has no ```layers block")
    direct, internal = {}, {}
    for number, line in enumerate(m.group(1).splitlines(), 1):
        if not line.strip():
            continue
        head, sep, tail = line.partition(":")
        if not sep:
            print(f"check-layers: error: {doc}: layers line {number} has no ':': {line!r}")
            sys.exit(2)
        names = tail.split()
        if head.startswith("internal "):
            internal[head.split(None, 1)[1].strip()] = set(names)
        else:
            layer = head.strip()
            unknown = [n for n in names if n not in direct]
            if unknown:
                print(f"check-layers: error: {doc}: layer {layer} uses {', '.join(unknown)}, "
                      "not declared above it (the block lists lower layers first)")
                sys.exit(2)
            direct[layer] = set(names)
    closure = {}
    for layer, uses in direct.items():  # lower layers come first, so theirs are known
        closure[layer] = set(uses).union(*(closure[u] for u in uses)) if uses else set()
    for header in internal:
        if header.split("/")[0] not in direct:
            print(f"check-layers: error: {doc}: internal header {header} of an unknown layer")
            sys.exit(2)
    return direct, closure, internal


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=pathlib.Path(__file__).resolve().parent.parent,
                    type=pathlib.Path, help="source tree (default: this script's)")
    args = ap.parse_args()
    src = args.root / "src" / "cwp"
    direct, closure, internal = read_layers(args.root / "docs" / "architecture.md")
    problems = []

    present = sorted(p.name for p in src.iterdir() if p.is_dir())
    for layer in present:
        if layer not in direct:
            problems.append(f"src/cwp/{layer}: a layer missing from docs/architecture.md")
    for layer in direct:
        if layer not in present:
            problems.append(f"docs/architecture.md: layer {layer} has no src/cwp/{layer}")

    for layer in present:
        if layer not in direct:
            continue
        private = src / layer / "private" / "cwp" / layer
        files = list((src / layer).iterdir()) + (list(private.iterdir()) if private.is_dir() else [])
        for path in sorted(files):
            if path.suffix not in (".h", ".cc"):
                continue
            is_test = path.name.endswith("_test.cc") or path.name.startswith("test_")
            rel = path.relative_to(args.root)
            for number, line in enumerate(path.read_text().splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                other, header = m.group(1), f"{m.group(1)}/{m.group(2)}"
                if other == layer:
                    continue
                if is_test:
                    if other == "app":
                        problems.append(f"{rel}:{number}: a test of {layer} includes {header}")
                    continue
                if other not in closure[layer]:
                    problems.append(f"{rel}:{number}: {layer} includes {header}, "
                                    f"but {other} is not below {layer}")
                elif header in internal and layer not in internal[header]:
                    problems.append(f"{rel}:{number}: {layer} includes {header}, "
                                    f"internal to {other}")
        cmake = src / layer / "CMakeLists.txt"
        if cmake.exists():
            for m in LINK.finditer(cmake.read_text()):
                if m.group(1) != layer:
                    continue
                for target in re.findall(r"\bcwp_([a-z_]+)\b", m.group(2)):
                    if target in direct and target != layer and target not in closure[layer]:
                        problems.append(f"{cmake.relative_to(args.root)}: cwp_{layer} links "
                                        f"cwp_{target}, which is not below {layer}")
    for p in problems:
        print(p)
    if problems:
        print(f"check-layers: {len(problems)} violation(s) of docs/architecture.md")
        return 1
    print(f"check-layers: {len(present)} layers follow docs/architecture.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
