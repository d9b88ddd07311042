"""loop_timing: each window's percentiles and a histogram whose counts add up exactly."""

import numpy as np
import pytest

from cams.runtime.loop_timing import EDGES_MS, WINDOW, LoopTiming


def test_a_window_reports_once_it_is_over_with_exact_bins():
    timing = LoopTiming()
    late = [0.0004, 0.001, 0.0011, 0.0099, 0.010, 0.5]  # s
    for x in late:
        timing.record(x, [0.002])
    assert timing.report(WINDOW - 0.1) is None  # not over yet
    out = timing.report(WINDOW)
    assert out["window"] == [0.0, WINDOW] and out["late_n"] == 6
    hist = out["late_hist"]
    assert len(hist) == len(EDGES_MS) and sum(hist) == 6
    edges = list(EDGES_MS)
    assert hist[edges.index(0.5)] == 1  # 0.4 ms
    assert hist[edges.index(1)] == 1  # 1.0 ms: an edge is its bin's upper bound
    assert hist[edges.index(2)] == 1  # 1.1 ms
    assert hist[edges.index(10)] == 2  # 9.9 and 10.0 ms
    assert hist[edges.index(500)] == 1  # 500 ms
    assert out["late_max_ms"] == pytest.approx(500.0)
    assert out["late_p50_ms"] == pytest.approx(np.percentile(1e3 * np.array(late), 50))
    assert out["odom_to_cmd_n"] == 6 and out["odom_to_cmd_hist"][edges.index(2)] == 6
    assert timing.report(WINDOW + 0.1) is None  # a new window, empty
