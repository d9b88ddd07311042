"""Issue 11: a corpus of broken mission, robot and terrain files, one broken thing each.

Each mission in ``tests/data/broken`` says on its first line (``# expect: ...``)
what the one problem line must contain: the key path, or for a file that is no
TOML at all, what is wrong with it. ``cams validate`` must exit 2 with that line
and never a traceback. Terrain files are referenced by ``terrain_<name>.toml``;
the robot files sit in ``tests/data/robots``.
"""

import subprocess
import sys
from pathlib import Path

import pytest

from cams import cli

CORPUS = Path(__file__).resolve().parent / "data" / "broken"
CASES = sorted(CORPUS.glob("*.toml"))

pytestmark = pytest.mark.slow


def _expected(path: Path) -> str:
    first = path.read_bytes().split(b"\n", 1)[0].decode()
    assert first.startswith("# expect: "), path
    return first.removeprefix("# expect: ")


def test_every_terrain_file_has_its_mission():
    terrain = {p.name for p in CORPUS.iterdir() if p.suffix in (".npy", ".npz")}
    named = {
        p.stem.removeprefix("terrain_").replace("_npy", ".npy").replace("_npz", ".npz")
        for p in CASES
    }
    assert terrain <= named


def _one_problem(path: Path, output: str) -> None:
    """The validation output names exactly one problem: the expected one."""
    want = _expected(path)
    assert f"{path}: invalid, 1 problem(s):" in output  # one broken thing, one problem
    lines = [line.strip() for line in output.splitlines() if line.startswith(f"  {path}: ")]
    assert len(lines) == 1 and want in lines[0], f"{want!r} not in:\n{output}"


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_broken_file_exits_2_naming_the_key(path, capsys):
    code = cli.main(["validate", str(path)])  # what `cams validate` runs, in this process
    said = capsys.readouterr()
    assert code == cli.EXIT_INVALID, said.out + said.err
    _one_problem(path, said.out + said.err)


def test_the_command_says_the_same_for_every_file_at_once():
    """One real ``cams validate`` process over the whole corpus: exit 2, no traceback."""
    run = subprocess.run(
        [sys.executable, "-m", "cams.cli", "validate", *map(str, CASES)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    output = run.stdout + run.stderr
    assert run.returncode == 2 and "Traceback" not in output, output
    for path in CASES:
        _one_problem(path, output)
