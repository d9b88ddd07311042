"""The `cams` command: help, version, validate and its exit codes."""

import subprocess
import sys
from pathlib import Path

import cams
from cams.cli import EXIT_INVALID, EXIT_OK, main

REPO = Path(__file__).resolve().parents[1]


def cams_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cams.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_commands_and_exit_codes():
    out = cams_cli("--help")
    assert out.returncode == 0
    assert "validate" in out.stdout and "exit codes" in out.stdout
    for code in ("0", "1", "2", "3", "130"):
        assert f"  {code} " in out.stdout


def test_version():
    out = cams_cli("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"cams {cams.__version__}"


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == EXIT_INVALID
    assert "usage: cams" in capsys.readouterr().out


def test_validate_shipped_missions_exit_0():
    files = sorted(str(p) for p in (REPO / "missions").glob("*.toml"))
    out = cams_cli("validate", *files)
    assert out.returncode == EXIT_OK, out.stderr
    assert len(files) >= 3 and all(f"{f}: valid" in out.stdout for f in files)
    assert "mission mars-site-prep" in out.stdout and "robots    6" in out.stdout


def test_validate_broken_file_exit_2_lists_every_problem(tmp_path):
    bad = tmp_path / "bad.toml"
    text = (REPO / "missions" / "quickstart.toml").read_text()
    bad.write_text(text.replace("seed = 7", "seed = -7").replace("alpha1 = 0.01", "alpha1 = -1"))
    out = cams_cli("validate", str(bad))
    assert out.returncode == EXIT_INVALID
    assert "2 problem(s)" in out.stderr
    assert f"{bad}: mission.seed:" in out.stderr and f"{bad}: planner.alpha1:" in out.stderr
    assert "Traceback" not in out.stderr


def test_validate_mixed_good_and_bad_exit_2(tmp_path):
    out = cams_cli("validate", str(REPO / "missions" / "quickstart.toml"), str(tmp_path / "x.toml"))
    assert out.returncode == EXIT_INVALID
    assert "quickstart.toml: valid" in out.stdout and "file not found" in out.stderr


def test_bad_usage_exit_2():
    out = cams_cli("validate")
    assert out.returncode == EXIT_INVALID and "usage" in out.stderr
