"""``cams new-behavior``: the package it writes installs, passes its test, runs, is listed."""

import subprocess
import sys

from conftest import CAMS, ROOT, pip_installed, summary

from cams import cli


def test_the_scaffold_installs_passes_its_test_runs_and_is_listed(tmp_path, launch, capsys):
    src = tmp_path / "src"
    assert cli.main(["new-behavior", "core_sample", str(src)]) == cli.EXIT_OK
    written = sorted(str(p.relative_to(src)) for p in src.rglob("*") if p.is_file())
    assert written == [
        "README.md",
        "cams_core_sample/__init__.py",
        "missions/core_sample.toml",
        "pyproject.toml",
        "tests/test_core_sample.py",
    ]
    assert '[project.entry-points."cams.behaviors"]' in (src / "pyproject.toml").read_text()
    with pip_installed(src, "cams-core-sample", "cams_core_sample", tmp_path / "pkg") as pkg:
        listing = subprocess.run(
            [*CAMS, "behaviors"], capture_output=True, text=True, cwd=ROOT, timeout=120
        )
        assert listing.returncode == 0, listing.stderr
        head = "core_sample  (cams-core-sample 0.1.0, cams_core_sample:CoreSample)"
        assert head in listing.stdout
        assert "duration (a number, default 5): seconds to stand still" in listing.stdout
        # its mission, end to end with cams run: processes talking over zenoh
        out = tmp_path / "run"
        run = launch(pkg / "missions" / "core_sample.toml", out, "--quiet")
        assert run.wait() == 0, run.output
        s = summary(out)
        assert s["result"] == "succeeded"
        assert [(t["id"], t["done_by"]) for t in s["tasks"]] == [("core-sample-1", "r1")]
        # and its own tests, as written
        own = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
            capture_output=True,
            text=True,
            cwd=pkg,
            timeout=600,
        )
        assert own.returncode == 0, own.stdout + own.stderr
        assert "2 passed" in own.stdout


def test_the_scaffold_refuses_a_bad_name_and_a_used_directory(tmp_path, capsys):
    assert cli.main(["new-behavior", "Core-Sample", str(tmp_path / "a")]) == cli.EXIT_INVALID
    assert "behaviour name: expected a lowercase identifier" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    assert cli.main(["new-behavior", "core_sample", str(used)]) == cli.EXIT_INVALID
    assert "expected a new or empty directory" in capsys.readouterr().err
    assert [p.name for p in used.iterdir()] == ["keep.txt"]  # nothing overwritten
