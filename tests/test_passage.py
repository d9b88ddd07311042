"""One-lane passages (cams.runtime.passage): the width across a robot's way, and who keeps a gap."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from cams.config.mission import load_mission
from cams.config.robot_model import load_robot_model
from cams.motion.traffic import Mate
from cams.motion.trajectory import trajectory_from_path
from cams.runtime.passage import Passage, stretches, widths
from cams.tools.crowds import header
from cams.world.site import site_maps

ROOT = Path(__file__).resolve().parent.parent
RES = 0.5


@pytest.fixture
def walled(tmp_path):
    """A flat 40 x 20 m site whose forbidden space leaves a band 6 cells high, 10 m long."""
    path = tmp_path / "flat.toml"
    path.write_text(
        header("flat", 40, 80)
        + '[[robots]]\nid = "r0"\nmodel = "atrv-mini"\nstart = [1.0, 1.0, 0.0]\n'
        + 'behaviors = ["path_planner"]\n[[tasks]]\nid = "t"\nbehavior = "path_planner"\n'
        + "goal = [3.0, 3.0, 0.0]\n"
    )
    mission = load_mission(path)
    site = site_maps(mission, mission.model_of("r0"), include_hidden=False)
    forbidden = np.zeros_like(site.forbidden)
    forbidden[:17, 30:50] = True  # y < 8.5 for 15 <= x < 25
    forbidden[23:, 30:50] = True  # y >= 11.5: free rows 17..22, six cells
    return dataclasses.replace(site, forbidden=forbidden)


def test_the_width_across_is_the_free_cells_either_side(walled):
    pts = np.array([[20.0, 10.0], [20.0, 9.0], [5.0, 10.0]])
    got = widths(walled, pts, np.zeros(3))
    # rows 17..22 free: from row 20 (y = 10) three free below and two above; from row 18 one
    # below and four above; in the open the casts stop at their length (4 m each side)
    assert got.tolist() == pytest.approx([5 * RES, 5 * RES, 8.0])
    across = widths(walled, np.array([[20.0, 10.0]]), np.array([np.pi / 2]))  # along the band
    assert across[0] == pytest.approx(8.0)


def test_a_straight_way_through_the_band_has_one_stretch_in_it(walled):
    model = load_robot_model(ROOT / "robots" / "atrv-mini.toml")
    traj = trajectory_from_path(np.array([[2.0, 10.0], [38.0, 10.0]]), model, start_theta=0.0)
    (stretch,) = stretches(traj, walled, need=3.0, mouth=2.0)
    xs = stretch.points[:, 0]
    # the walled cells' samples run from x = 15 to 24.5, each cell half a cell either side
    assert 15.0 - RES / 2 <= xs.min() < 15.0 + RES and 24.5 - RES < xs.max() <= 24.5 + RES / 2
    assert stretch.heading == pytest.approx([1.0, 0.0])
    at_mouth = traj.samples(np.array([stretch.t_mouth]))[0, 0]
    assert at_mouth == pytest.approx(xs.min() - 2.0, abs=0.3)  # 2 m before the narrow part
    assert stretches(traj, walled, need=2.0, mouth=2.0) == []  # 2.5 m is wide enough for 2 m


def mate(rank, pose, ahead=(), lost=False):
    m = Mate(f"m{rank}", 0.4, 0.5, rank, t=0.0, pose=pose, lost=lost)
    m.ahead = np.asarray(ahead, dtype=float).reshape(-1, 2)
    m.ahead_dt = 0.5
    return m


def test_who_keeps_a_passage(walled):
    model = load_robot_model(ROOT / "robots" / "atrv-mini.toml")
    traj = trajectory_from_path(np.array([[2.0, 10.0], [38.0, 10.0]]), model, start_theta=0.0)
    (stretch,) = stretches(traj, walled, need=3.0, mouth=2.0)
    passage = Passage(need=3.0, keep=2.0, mouth=2.0)
    westward = [[20.0 - k, 10.0] for k in range(1, 9)]
    eastward = [[20.0 + k, 10.0] for k in range(1, 9)]
    coming = [[30.0 - k, 10.0] for k in range(1, 9)]  # from x = 30, into the band

    def keeper(*mates, me=(5.0, 10.0), rank=3):
        return passage.against(stretch, list(mates), me, rank, now=0.0)

    assert keeper(mate(5, (20.0, 10.0))).id == "m5"  # standing in it
    assert keeper(mate(5, (20.0, 10.0), westward)).id == "m5"  # in it, coming the other way
    assert keeper(mate(1, (20.0, 10.0), eastward)) is None  # in it, going the same way
    # about to enter from the other end: the nearer goes first, as near the right of way
    assert keeper(mate(5, (30.0, 10.0), coming)).id == "m5"  # 5.5 m from it; this one 10
    assert keeper(mate(1, (30.0, 10.0), coming), me=(12.0, 10.0)) is None  # 3 m: this one
    even = (15.0 - (30.0 - 24.5), 10.0)  # as far from the west end as the mate from the east
    assert keeper(mate(1, (30.0, 10.0), coming), me=even).id == "m1"  # it has the right of way
    assert keeper(mate(5, (30.0, 10.0), coming), me=even) is None  # this one has
    assert keeper(mate(5, (20.0, 10.0), westward, lost=True)) is None  # lost: an obstacle only
    assert keeper(mate(1, (5.0, 3.0))) is None  # standing elsewhere
