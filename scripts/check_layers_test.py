"""Tests of scripts/check-layers.py on small trees with known violations."""
import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).resolve().parent / "check-layers.py"

DOC = """# Architecture
```layers
core:
sim: core
render: sim
app: render
internal sim/detail.h:
```
"""


def make_tree(tmp: pathlib.Path, files: dict) -> pathlib.Path:
    (tmp / "docs").mkdir()
    (tmp / "docs" / "architecture.md").write_text(files.pop("doc", DOC))
    for layer in ("core", "sim", "render", "app"):
        (tmp / "src" / "cwp" / layer).mkdir(parents=True)
    for name, text in files.items():
        (tmp / "src" / "cwp" / name).write_text(text)
    return tmp


def run(tree: pathlib.Path):
    r = subprocess.run([sys.executable, str(SCRIPT), "--root", str(tree)],
                       capture_output=True, text=True)
    return r.returncode, r.stdout


def test_a_tree_following_the_order_passes(tmp_path):
    tree = make_tree(tmp_path, {
        "render/a.cc": '#include "cwp/sim/s.h"\n#include "cwp/core/c.h"\n',
        "sim/detail.cc": '#include "cwp/sim/detail.h"\n',
        "core/c_test.cc": '#include "cwp/render/r.h"\n',
    })
    assert run(tree) == (0, "check-layers: 4 layers follow docs/architecture.md\n")


def test_an_upward_include_is_named_with_file_and_line(tmp_path):
    tree = make_tree(tmp_path, {"sim/s.h": '#pragma once\n#include "cwp/render/r.h"\n'})
    rc, out = run(tree)
    assert rc == 1
    assert "src/cwp/sim/s.h:2: sim includes render/r.h, but render is not below sim" in out


def test_an_internal_header_of_another_layer_is_refused(tmp_path):
    tree = make_tree(tmp_path, {"render/a.cc": '#include "cwp/sim/detail.h"\n'})
    rc, out = run(tree)
    assert rc == 1
    assert "render includes sim/detail.h, internal to sim" in out


def test_a_cmake_link_upward_is_refused(tmp_path):
    tree = make_tree(tmp_path, {
        "sim/CMakeLists.txt": "add_library(cwp_sim s.cc)\n"
                              "target_link_libraries(cwp_sim PUBLIC cwp_core PRIVATE cwp_render)\n"})
    rc, out = run(tree)
    assert rc == 1
    assert "cwp_sim links cwp_render, which is not below sim" in out


def test_a_test_including_the_app_is_refused(tmp_path):
    tree = make_tree(tmp_path, {"sim/s_test.cc": '#include "cwp/app/main.h"\n'})
    rc, out = run(tree)
    assert rc == 1 and "a test of sim includes app/main.h" in out


def test_a_layer_missing_from_the_document_is_refused(tmp_path):
    tree = make_tree(tmp_path, {})
    (tree / "src" / "cwp" / "extra").mkdir()
    rc, out = run(tree)
    assert rc == 1 and "src/cwp/extra: a layer missing from docs/architecture.md" in out


def test_a_block_using_a_layer_before_it_is_declared_exits_2(tmp_path):
    tree = make_tree(tmp_path, {"doc": "```layers\nsim: core\ncore:\n```\n"})
    rc, out = run(tree)
    assert rc == 2 and "layer sim uses core, not declared above it" in out
