"""``cams new-behavior``: the drill case from scaffold to run, its refusals, its own tests."""

import subprocess
import sys

from conftest import CAMS, ROOT, pip_installed, summary

from cams import cli

DEEP = """
[[robots]]
id = "d2"
model = "drill-rover"
start = [3.0, 2.0, 0.0]
behaviors = ["drill"]

[[tasks]]
id = "drill-2"
behavior = "drill"
site = [12.0, 8.0]

[tasks.params]
depth = 5.0
"""


def test_the_drill_case_end_to_end(tmp_path, launch, capsys):
    """Scaffold, install, validation refuses what no drill reaches, a run, its own tests."""
    src = tmp_path / "src"
    assert cli.main(["new-behavior", "drill", str(src)]) == cli.EXIT_OK
    assert f"pip install {src}   then   cams behaviors drill" in capsys.readouterr().out
    written = sorted(str(p.relative_to(src)) for p in src.rglob("*") if p.is_file())
    assert written == [
        "README.md",
        "cams_drill/__init__.py",
        "missions/drill.toml",
        "pyproject.toml",
        "robots/drill-rover.toml",
        "tests/test_drill.py",
    ]
    assert '[project.entry-points."cams.behaviors"]' in (src / "pyproject.toml").read_text()
    code = (src / "cams_drill" / "__init__.py").read_text()
    assert "class DrillTool" in code and '{"drill": DrillTool}' in code  # no clash with Drill
    assert all(
        line.startswith("from cams.behavior import") or "cams." not in line
        for line in code.splitlines()
        if "import" in line
    )  # the stable API only
    with pip_installed(src, "cams-drill", "cams_drill", tmp_path / "pkg") as pkg:
        listing = subprocess.run(
            [*CAMS, "behaviors"], capture_output=True, text=True, cwd=ROOT, timeout=120
        )
        assert listing.returncode == 0, listing.stderr
        assert "drill  (cams-drill 0.1.0, cams_drill:Drill)" in listing.stdout
        assert "depth (a number, default 1): m to work down at the site" in listing.stdout
        # two drills of max_depth 3 and a task 5 m deep: refused before anything starts
        deep = pkg / "missions" / "deep.toml"
        deep.write_text(
            (pkg / "missions" / "drill.toml").read_text().replace('id = "r1"', 'id = "d1"') + DEEP
        )
        for command in ("validate", "run"):
            said = subprocess.run(
                [*CAMS, command, str(deep)], capture_output=True, text=True, cwd=ROOT, timeout=120
            )
            assert said.returncode == cli.EXIT_INVALID, said.stdout + said.stderr
            assert (
                f"{deep}: tasks[1].params.depth: 5 m is deeper than any capable robot's drill "
                "(max_depth 3 m: d1, d2)"
            ) in said.stderr, said.stderr
        # its own mission, end to end with cams run: processes talking over zenoh
        out = tmp_path / "run"
        run = launch(pkg / "missions" / "drill.toml", out, "--quiet")
        assert run.wait() == 0, run.output
        s = summary(out)
        assert s["result"] == "succeeded"
        assert [(t["id"], t["done_by"]) for t in s["tasks"]] == [("drill-1", "r1")]
        assert next(r for r in s["robots"] if r["id"] == "r1")["distance"] > 8.0  # it drove
        # and its own tests, as written: cams.testing's body, the refusal, cams run
        own = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests"],
            capture_output=True,
            text=True,
            cwd=pkg,
            timeout=600,
        )
        assert own.returncode == 0, own.stdout + own.stderr
        assert "3 passed" in own.stdout


def test_the_scaffold_says_pip_install_a_path_not_a_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["new-behavior", "drill"]) == cli.EXIT_OK
    assert "pip install ./cams-drill   then" in capsys.readouterr().out
    assert (tmp_path / "cams-drill" / "robots" / "drill-rover.toml").is_file()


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
