"""Disks (issue 14): a run directory that cannot be written, and one that fills up mid-run.

The full disk is a small tmpfs the test mounts (root only; skipped otherwise),
so the recorder really meets ENOSPC while the mission runs.
"""

import json
import os
import subprocess

import pytest
from conftest import CAMS, dwell_mission

from cams.net.record import read_meta, read_recording

pytestmark = pytest.mark.slow


@pytest.fixture
def small_disk(tmp_path):
    """A mounted tmpfs: ``small_disk(size, ro=False)`` returns its mount point."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mounted = []

    def mount(size: str, ro: bool = False):
        point = tmp_path / f"disk{len(mounted)}"
        point.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(point)],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(point)
        return point

    yield mount
    for point in mounted:
        subprocess.run(["umount", "-l", str(point)], capture_output=True, timeout=30)


def test_a_read_only_disk_is_refused_in_one_line(tmp_path, small_disk, child_env):
    mission = dwell_mission(tmp_path, mission_id="ro")
    disk = small_disk("1m", ro=True)
    done = subprocess.run(
        [*CAMS, "run", str(mission), "--out", str(disk / "run")],
        capture_output=True, text=True, timeout=120, env={**os.environ, **child_env},
    )  # fmt: skip
    assert done.returncode == 2, done
    (line,) = done.stderr.strip().splitlines()
    assert (
        line == f"cams run: {disk / 'run'}: cannot write the run directory: Read-only file system"
    )
    assert done.stdout == ""  # nothing started


def test_a_full_disk_mid_run_truncates_the_recording_not_the_mission(
    tmp_path, small_disk, launch, child_env
):
    mission = dwell_mission(tmp_path, work=(20.0, 20.0), mission_id="full")
    out = small_disk("96k") / "run"
    run = launch(mission, out, "--speed", "max", "--quiet", env=child_env)
    assert run.wait() == 0, run.output  # the mission still succeeded
    assert "truncated" in run.output.lower() and "space" in run.output.lower(), run.output
    assert list(read_recording(out))  # what was recorded is still readable
    # the recorder's reserve left room to say so in meta.json and to write the summary
    meta = read_meta(out)
    assert meta["truncated"].startswith("bus.msgpack stopped after "), meta
    assert meta["truncated"].endswith("No space left on device") and meta["result"] == "succeeded"
    assert "mission full: succeeded" in run.output and "TRUNCATED" in run.output
    s = json.loads((out / "summary.json").read_text())
    assert s["result"] == "succeeded" and all(t["done"] for t in s["tasks"])
    assert not (out / ".reserve").exists()
