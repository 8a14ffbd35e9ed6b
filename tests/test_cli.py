"""The pss-opt command."""

import subprocess
import sys

import pytest

from pss_opt.cli import main


def test_show_all_writes_one_figure_per_problem(tmp_path):
    assert main(["show", "all", "--out", str(tmp_path)]) == 0
    for name in ("case1", "case2", "case3"):
        png = tmp_path / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 10_000


def test_show_one_to_a_file(tmp_path):
    out = tmp_path / "c1.png"
    assert main(["show", "case1", "--out", str(out)]) == 0
    assert out.exists()


@pytest.mark.parametrize("argv,words", [(["show", "case9"], "unknown problem 'case9'"),
                                        (["show", "/nonexistent/x.toml"], "does not exist"),
                                        (["learn", "case2", "--runs", "0"],
                                         "runs must be an integer >= 1"),
                                        (["validate-kinematics", "case2", "--runs", "0"],
                                         "runs must be an integer >= 1"),
                                        (["learn", "case2", "--jobs", "0"],
                                         "n_jobs must be a non-zero integer"),
                                        (["reproduce", "case2", "-j", "0", "--out", "/tmp"],
                                         "n_jobs must be a non-zero integer")])
def test_user_errors_print_one_line_and_exit_2(argv, words):
    proc = subprocess.run([sys.executable, "-m", "pss_opt.cli", *argv], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0]


def test_reproduce_passes_runs_on(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pss_opt.cli", "reproduce", "case1", "--runs",
                           "-1", "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "runs must be an integer >= 1" in proc.stderr


def test_learn_then_validate_kinematics_from_the_saved_schema(tmp_path, capsys):
    out = tmp_path / "case2.schema"
    assert main(["learn", "case2", "--out", str(out), "--quiet", "--jobs", "2"]) == 0
    assert "wrote" in capsys.readouterr().out and out.stat().st_size > 10_000
    assert main(["validate-kinematics", "case2", "--schema", str(out), "-n", "200"]) == 0
    text = capsys.readouterr().out
    assert "forward error" in text and "cosine median" in text


def test_validate_kinematics_with_a_missing_schema_exits_2():
    proc = subprocess.run([sys.executable, "-m", "pss_opt.cli", "validate-kinematics", "case2",
                           "--schema", "/nonexistent.schema"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "no such file" in proc.stderr
