"""Cost and latency of the operator's console: 32 robots at ``--speed max`` with the console
and one browser attached, against the same run without the console, in the same run.

Run: ``python -m benchmarks.console [--mission FILE] [--rounds N]``.

Each round runs the seeded mission twice, in rotating order so that drift of the
machine falls on both alike: ``--quiet`` (the peer) and ``--quiet --console 0`` with
one headless Chromium page open on the console (Playwright, the system's Chromium).
Figures:

- state → page latency, p50 and p99 over every frame the page drew: the page stamps
  each frame it draws (``window.camsDrawn``: the first robot's state time and the
  wall clock, after the frame is laid out); this process hears that robot's states
  itself (one subscriber to one robot's key) and stamps when each came. The
  difference is the time from a state on the bus to the page showing it (mission
  control's view period, its routing, the console, the socket and the browser);
- speed: simulated seconds per wall second (start to end of ``cams run``), best of
  the rounds, as a ratio against ``--quiet`` (target ≥ 0.95);
- CPU: the run's processes' CPU seconds (launcher, control, robots or hosts, and the
  console; not the browser), median of the rounds, as a ratio.

Targets (issue 31): p99 ≤ 250 ms, speed ≥ 0.95 × without the console.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks.live_overhead import _watch
from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Keys

ROOT = Path(__file__).resolve().parent.parent
MODES = ("quiet", "console")


class Arrivals:
    """When each state of one robot came (wall clock, ms), from this process's own session."""

    def __init__(self, endpoint: str, mission_id: str, robot: str):
        self.bus = Bus(Keys(mission_id), BusConfig(mode="client", connect=(endpoint,)))
        self.bus.subscribe(self.bus.keys.state(robot))
        self.at: dict[float, float] = {}
        self.going = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while self.going:
            got = self.bus.poll(0.2)
            if got is not None and got.kind == "state":
                self.at.setdefault(got.message.t, got.received * 1000.0)

    def close(self) -> None:
        self.going = False
        self.thread.join()
        self.bus.close()


def run_once(mission: Path, mode: str) -> dict[str, Any]:
    """One ``cams run``: wall and CPU seconds, simulated seconds, and (console) latencies."""
    m = load_mission(mission)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "cams.cli", "run", str(mission), "--speed", "max"]
        cmd += ["--out", tmp, "--quiet"] + (["--console", "0"] if mode == "console" else [])
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        latencies: list[float] = []
        parts: list[tuple[float, float]] = []  # (state -> console, console -> drawn), ms
        if mode == "quiet":
            threading.Thread(target=proc.stdout.read, daemon=True).start()
            used = _watch(proc, mission)
            wall = time.monotonic() - t0
        else:
            endpoint = url = ""
            for line in proc.stdout:
                if "recording to" in line:
                    endpoint = line.split(" on ")[-1].split(";")[0]
                if line.startswith("cams run: console on "):
                    url = line.removeprefix("cams run: console on ").strip()
                    break
            threading.Thread(target=proc.stdout.read, daemon=True).start()
            arrivals = Arrivals(endpoint, m.id, m.robots[0].id)
            from playwright.sync_api import sync_playwright

            with sync_playwright() as p:
                chromium = shutil.which("chromium") or shutil.which("chromium-browser")
                browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
                page = browser.new_page(viewport={"width": 1500, "height": 900})
                page.goto(url)
                used = _watch(proc, mission)
                wall = time.monotonic() - t0
                drawn = page.evaluate("() => window.camsDrawn")
                browser.close()
            arrivals.close()
            for _, robot_t, drawn_ms, console_ms in drawn:
                came = arrivals.at.get(robot_t)
                if came is not None:
                    latencies.append(drawn_ms - came)
                    parts.append((console_ms - came, drawn_ms - console_ms))
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    return {
        "wall": wall,
        "cpu": used,
        "sim": float(summary["sim_time"]),
        "lat": latencies,
        "parts": parts,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "fleet-32.toml")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    mission = args.mission.resolve()
    speed: dict[str, list[float]] = {m: [] for m in MODES}
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    lat: list[float] = []
    for i in range(args.rounds):
        for mode in MODES[i % 2 :] + MODES[: i % 2]:
            got = run_once(mission, mode)
            speed[mode].append(got["sim"] / got["wall"])
            cpu[mode].append(got["cpu"])
            lat += got["lat"]
            extra = ""
            if len(got["lat"]) >= 2:
                q = statistics.quantiles(got["lat"], n=100)
                a = statistics.quantiles([p[0] for p in got["parts"]], n=100)
                b = statistics.quantiles([p[1] for p in got["parts"]], n=100)
                extra = (
                    f", {len(got['lat'])} frames drawn, latency p50 {q[49]:.0f} ms p99 {q[98]:.0f}"
                    f" ms (state -> console p50 {a[49]:.0f} p99 {a[98]:.0f}, console -> drawn "
                    f"p50 {b[49]:.0f} p99 {b[98]:.0f})"
                )
            print(
                f"round {i + 1} {mode:<7} {got['sim']:7.1f} s simulated in {got['wall']:6.2f} s "
                f"wall ({got['sim'] / got['wall']:5.1f}x), {got['cpu']:6.2f} s CPU{extra}",
                flush=True,
            )
    best = max(speed["console"]) / max(speed["quiet"])
    steady = statistics.median(cpu["quiet"]) / statistics.median(cpu["console"])
    print(
        f"console vs --quiet: speed ratio {best:.3f} (best {max(speed['console']):.1f}x vs "
        f"{max(speed['quiet']):.1f}x; target >= 0.95), CPU ratio {steady:.3f} (median "
        f"{statistics.median(cpu['console']):.2f} s vs {statistics.median(cpu['quiet']):.2f} s)"
    )
    if len(lat) >= 2:
        q = statistics.quantiles(lat, n=100)
        print(
            f"state -> page latency over {len(lat)} frames: p50 {q[49]:.0f} ms, p99 {q[98]:.0f} ms"
            f" (target p99 <= 250 ms){'' if q[98] <= 250 else ': NOT MET'}"
        )
    else:
        print("state -> page latency: no frame drawn (is Chromium there?)")


if __name__ == "__main__":
    main()
