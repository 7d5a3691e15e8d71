"""Tests of scripts/fuzz_table.py: fuzz.sh's per-target results into the table
`cwp tables` prints, a rerun target replacing its row, bad input refused."""
import json
import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).resolve().parent / "fuzz_table.py"


def run(table, tsv_text, limit, tmp):
    tsv = tmp / "results.tsv"
    tsv.write_text(tsv_text)
    return subprocess.run([sys.executable, str(SCRIPT), str(table), str(tsv), limit, "25"],
                          capture_output=True, text=True)


def test_rows_by_target_and_a_rerun_replaces_only_its_row(tmp_path):
    table = tmp_path / "fuzz.json"
    r = run(table, "tello_state\t10000000\t6891\t1469.2\t477\t0\ncsv\t200\t100\t2.0\t50\t0\n",
            "10000000 executions", tmp_path)
    assert r.returncode == 0, r.stderr
    r = run(table, "csv\t10000000\t13698\t732.5\t671\t0\n", "10000000 executions", tmp_path)
    assert r.returncode == 0, r.stderr
    t = json.loads(table.read_text())
    assert t["format"] == "cwp-bench-table"
    assert t["rows"] == [["csv", 10000000, 13698, 732.5, 671, 0, "10000000 executions"],
                         ["tello_state", 10000000, 6891, 1469.2, 477, 0, "10000000 executions"]]
    assert [r["target"] for r in t["results"]] == ["csv", "tello_state"]
    assert all(r["commit"] and r["date_utc"].endswith("Z") and "niceness" in r for r in t["results"])


def test_a_crash_without_final_stats_is_null(tmp_path):
    table = tmp_path / "fuzz.json"
    r = run(table, "flight_dataset\t\t\t3.1\t\t1\n", "60 s", tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(table.read_text())["rows"] == [["flight_dataset", None, None, 3.1, None, 1, "60 s"]]


def test_bad_input_is_refused_and_nothing_is_written(tmp_path):
    table = tmp_path / "fuzz.json"
    r = run(table, "csv\t12x\t1\t1.0\t1\t0\n", "60 s", tmp_path)
    assert r.returncode != 0 and "csv: executions '12x' is not a number" in r.stderr
    r = run(table, "csv\t1\t1\n", "60 s", tmp_path)
    assert r.returncode != 0 and "has 3 fields, not 6" in r.stderr
    assert not table.exists()
    table.write_text(json.dumps({"format": "cwp-bench-table", "header": ["x"], "rows": [], "results": []}))
    r = run(table, "csv\t1\t1\t1.0\t1\t0\n", "60 s", tmp_path)
    assert r.returncode != 0 and "is not a table fuzz.sh wrote" in r.stderr
