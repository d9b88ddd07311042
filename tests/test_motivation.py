"""The motivation figure: PNG of the expected size with something drawn, from an engine run."""

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from cams import cli
from cams.config.mission import AllianceParams
from cams.team.teamsim import SimTask, TeamSim
from cams.tools.motivation import plot_motivation

ROOT = Path(__file__).resolve().parents[1]


def _check_png(path, width_px, height_px):
    img = mpimg.imread(path)
    assert img.shape[:2] == (height_px, width_px)
    rgb = img[..., :3].reshape(-1, 3)
    ink = np.any(rgb < 0.9, axis=1).mean()
    assert 0.02 < ink < 0.6  # lines and text, neither blank nor a solid fill
    assert len(np.unique((rgb * 255).astype(np.uint8), axis=0)) > 20
    return img


def test_plot_from_an_engine_run_has_one_panel_per_robot(tmp_path):
    p = AllianceParams(theta=10.0, delta_slow=0.1, delta_fast=2.0, phi=100.0)
    sets = {"a": {"x": p, "y": p}, "b": {"x": p}}
    sim = TeamSim(sets, [SimTask("x", 20.0), SimTask("y", 10.0)], fail_at={"a": 12.0})
    run = sim.run(60.0)
    thresholds = {r: {j: q.theta for j, q in e.sets.items()} for r, e in sim.engines.items()}
    out = plot_motivation(
        run.trace, tmp_path / "fig.png", thresholds, width=8.0, panel_height=2.5, dpi=80
    )
    img = _check_png(out, 640, 400)
    # the two panels differ: a's ends at its failure, b's takes over later
    top, bottom = img[: img.shape[0] // 2], img[img.shape[0] // 2 :]
    assert not np.array_equal(top, bottom)


def test_plot_needs_robots(tmp_path):
    with pytest.raises(ValueError, match="no robots"):
        plot_motivation([], tmp_path / "x.png", {})


def test_cams_motivation_command_writes_the_figure(tmp_path, capsys):
    out = tmp_path / "q.png"
    code = cli.main(
        [
            "motivation",
            str(ROOT / "missions" / "quickstart.toml"),
            "-o",
            str(out),
            "--until",
            "120",
            "--fail",
            "scout1@40",
        ]
    )
    assert code == cli.EXIT_OK and f"wrote {out}" in capsys.readouterr().out
    _check_png(out, 1000, 600)  # 3 robots x 2 in at 100 dpi, 10 in wide


def test_cams_motivation_rejects_an_unknown_robot(tmp_path, capsys):
    code = cli.main(
        [
            "motivation",
            str(ROOT / "missions" / "quickstart.toml"),
            "-o",
            str(tmp_path / "q.png"),
            "--fail",
            "nobody@3",
        ]
    )
    assert code == cli.EXIT_INVALID
    assert "no robot 'nobody' to fail" in capsys.readouterr().err
    assert not (tmp_path / "q.png").exists()
