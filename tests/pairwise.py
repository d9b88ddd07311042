"""The tests' own contact oracle: every pair of robots at every recorded tick, from the states."""

import collections
import math
from pathlib import Path

from conftest import summary

from cams.config.mission import load_mission
from cams.net.messages import decode
from cams.net.record import read_recording


def poses_by_tick(run_dir: Path) -> dict[int, dict[str, list[float]]]:
    """Every robot's true pose at every tick, from the recorded states."""
    out: dict[int, dict[str, list[float]]] = collections.defaultdict(dict)
    for rec in read_recording(run_dir):
        if rec.payload is not None and rec.key.endswith("/state"):
            s = decode("state", rec.payload)
            out[s.tick][s.robot] = s.pose
    return out


def worst_gaps(run_dir: Path, mission_file: Path) -> tuple[dict[tuple[str, str], float], int]:
    """Per pair, the smallest surface gap over the run; and how many pair-ticks overlapped."""
    mission = load_mission(mission_file)
    radius = {r.id: mission.model_of(r.id).geometry.footprint_radius for r in mission.robots}
    worst: dict[tuple[str, str], float] = {}
    overlapping = 0
    for poses in poses_by_tick(run_dir).values():
        ids = sorted(poses)
        for i, a in enumerate(ids):
            for b in ids[i + 1 :]:
                gap = math.dist(poses[a][:2], poses[b][:2]) - radius[a] - radius[b]
                worst[a, b] = min(worst.get((a, b), math.inf), gap)
                overlapping += gap < 0.0
    return worst, overlapping


def events(run_dir: Path, kind: str | None = None) -> list:
    """The recorded events (of one kind)."""
    found = []
    for rec in read_recording(run_dir):
        if rec.payload is not None and rec.key.endswith("/event"):
            e = decode("event", rec.payload)
            if kind is None or e.event == kind:
                found.append(e)
    return found


def assert_no_contact(run_dir: Path, mission_file: Path) -> dict[tuple[str, str], float]:
    """No two bodies ever overlapped, by the recording and by the summary."""
    worst, overlapping = worst_gaps(run_dir, mission_file)
    assert overlapping == 0, sorted(worst.items(), key=lambda kv: kv[1])[:5]
    assert summary(run_dir)["collisions"] == 0
    assert not events(run_dir, "collision")
    return worst
