"""Tests of scripts/check-function-length.py on small trees with known lengths."""
import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).resolve().parent / "check-function-length.py"


def function(name: str, lines: int, comment: str = "") -> str:
    body = "".join(f"  x += {i};\n" for i in range(lines - 3))
    return f"{comment}int {name}(int x) {{\n{body}  return x;\n}}\n\n"


def run(tmp: pathlib.Path, files: dict):
    for name, text in files.items():
        path = tmp / "src" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    r = subprocess.run([sys.executable, str(SCRIPT), "--root", str(tmp), "src"],
                       capture_output=True, text=True)
    return r.returncode, r.stdout


def test_a_function_of_80_lines_passes(tmp_path):
    assert run(tmp_path, {"a.cc": function("Short", 80)})[0] == 0


def test_a_function_of_81_lines_fails_naming_it(tmp_path):
    code, out = run(tmp_path, {"a.cc": function("Short", 10) + function("Long", 81)})
    assert code == 1
    assert "src/a.cc:" in out and "Long, 81 lines" in out and "Short" not in out


def test_a_long_function_with_a_reason_passes(tmp_path):
    reason = "// Why it is whole.\n// Long: one loop whose steps share state.\n"
    assert run(tmp_path, {"a.cc": function("Long", 120, reason)})[0] == 0


def test_a_comment_without_the_marker_is_not_a_reason(tmp_path):
    assert run(tmp_path, {"a.cc": function("Long", 120, "// It is long.\n")})[0] == 1


def test_tests_are_not_checked(tmp_path):
    assert run(tmp_path, {"a_test.cc": function("Long", 200)})[0] == 0
