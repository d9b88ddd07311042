"""The README and docs/ say only what runs: every ``sh`` block a reader is told to run is run.

The blocks run in the order a reader meets them — the README first, then the pages of
``docs/`` by name — one after another in one working directory that holds the
repository's files, so a page can go on from a run an earlier block made (the
README's first mission is ``runs/first``; the Foxglove page exports it) instead of
starting its own. ``cams run`` without ``--speed`` or ``--realtime`` gets
``--speed max``: the same mission, as fast as the team can go.

A block that cannot run here says so in an HTML comment on the line before it, with
why (an empty reason is an error):

- ``<!-- docs-test: skip: WHY -->``: not run (it serves until a viewer is done, installs
  into the running environment, takes twenty minutes, ...);
- ``<!-- docs-test: ci: WHY -->``: ``.ci/run`` runs each of its command lines verbatim,
  which the test checks.

A block without a marker may not run ``pip`` or ``pytest``: it would install into, or
run, the environment the suite itself runs in.

The generated command reference (``docs/cli.md``) is compared with the parsers.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import ROOT, our_processes

from cams.cli import reference

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})\s*([\w+-]*)")
MARKER = re.compile(r"^\s*<!--\s*docs-test:\s*(\w+)\s*:\s*(.*?)\s*-->\s*$")
KINDS = ("skip", "ci")
BLOCK_TIMEOUT = 240  # wall seconds; a block that takes longer is broken, not slow


@dataclass(frozen=True)
class Block:
    """One fenced ``sh`` block of a page, and the marker on the line before it."""

    page: Path
    line: int  # of the opening fence, 1-based
    text: str
    kind: str  # "run", or a marker's kind
    why: str

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"

    def commands(self) -> list[str]:
        """Its command lines, comments and blank lines left out."""
        lines = (line.split(" #")[0].strip() for line in self.text.splitlines())
        return [line for line in lines if line and not line.startswith("#")]


def blocks(page: Path) -> list[Block]:
    """The ``sh`` blocks of a Markdown page, in order (fences inside lists too)."""
    found, lines = [], page.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, lang = m.groups()
        end = i + 1
        while end < len(lines) and not lines[end].strip().startswith(fence):
            end += 1
        if lang == "sh":
            before = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
            marker = MARKER.match(before)
            kind, why = marker.groups() if marker else ("run", "")
            body = "\n".join(line.removeprefix(indent) for line in lines[i + 1 : end])
            found.append(Block(page, i + 1, body, kind, why))
        i = end + 1
    return found


ALL = [b for page in PAGES for b in blocks(page)]


def test_the_pages_have_blocks_and_every_marker_is_known_and_says_why():
    assert sum(b.kind == "run" for b in ALL) >= 2, [b.where for b in ALL]
    for b in ALL:
        assert b.kind in ("run", *KINDS), f"{b.where}: unknown docs-test marker {b.kind!r}"
        assert b.kind == "run" or b.why, f"{b.where}: a docs-test marker must say why"
        # never into the environment the suite runs in, never the suite inside itself
        for command in b.commands() if b.kind == "run" else []:
            words = re.split(r"[\s;&|()]+", command)
            assert not ({"pip", "pytest"} & set(words)), (
                f"{b.where}: {command!r} would install into, or run, the test environment: "
                "give the block a docs-test marker (skip or ci) saying why"
            )
    for page in PAGES:
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if "docs-test" in line:
                assert MARKER.match(line), f"{page.relative_to(ROOT)}:{n}: malformed marker"


def test_the_readme_is_a_guide_with_the_two_set_up_commands():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 400
    first = [b.commands() for b in blocks(ROOT / "README.md")][:2]
    assert first == [
        ["pip install . && cams run missions/quickstart.toml"],
        ["pip install '.[test]' && pytest"],
    ]


def test_what_ci_is_said_to_run_it_runs():
    script = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    said = [b for b in ALL if b.kind == "ci"]
    assert said
    for b in said:
        for command in b.commands():
            assert command in script, f"{b.where}: .ci/run does not run {command!r}"


def test_the_command_reference_is_the_parsers():
    # the page of this checkout: in CI cams is installed, not run from the checkout
    assert reference.written(ROOT / reference.PAGE) == reference.reference(), (
        "docs/cli.md is out of date: run python -m cams.cli.reference"
    )


def fastest(command: str) -> str:
    """``cams run`` as fast as the team can go, when the command leaves the speed open."""
    words = shlex.split(command)
    if words[:2] != ["cams", "run"] or {"--speed", "--realtime"} & set(words):
        return command
    return f"{command} --speed max"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """A directory that looks like the repository to a reader's commands, runs/ aside."""
    work = tmp_path_factory.mktemp("reader")
    for entry in ROOT.iterdir():
        if entry.name not in {".git", "runs", "site"}:
            (work / entry.name).symlink_to(entry)
    yield work
    for pid in our_processes(str(work)):
        os.kill(pid, signal.SIGKILL)


def run(block: Block, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The block's commands in a shell that stops at the first failure; always ended."""
    script = "\n".join(fastest(c) for c in block.commands())
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.Popen(
        ["bash", "-e", "-o", "pipefail", "-c", script],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        out, _ = proc.communicate(timeout=BLOCK_TIMEOUT)
    except subprocess.TimeoutExpired:
        out = f"(still running after {BLOCK_TIMEOUT} s)"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)  # cams run shuts its processes down in order
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out)


@pytest.mark.slow
def test_every_block_a_reader_is_told_to_run_runs(workdir):
    runnable = [b for b in ALL if b.kind == "run"]
    for b in runnable:
        done = run(b, workdir)
        assert done.returncode == 0, f"{b.where}: exit {done.returncode}\n{b.text}\n{done.stdout}"
    # what the README's first mission promises is there
    first = workdir / "runs" / "first"
    assert (first / "summary.json").is_file() and (first / "report" / "index.html").is_file()
    assert '"result": "succeeded"' in (first / "summary.json").read_text()
