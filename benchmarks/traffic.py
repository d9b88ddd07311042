"""Traffic: seeded crowded missions run with solid robots and with ghosts, in the same run.

The four kinds of crowd of :mod:`cams.tools.crowds` (dump, pass, corridors,
crossing), each generated for 8 to 32 robots on flat ground.

Each mission runs twice with ``cams run --speed max``: as shipped (robots avoid
each other) and with ``CAMS_TRAFFIC=ghost`` (bodies pass through each other; the
peer). Prints contacts (target 0) and deadlocks (``deadlock`` events, target 0)
of the solid run, the ghosts' contacts (how crowded the mission is), and the
makespan ratio solid / ghost (target <= 1.15, issue "Robots are solid").

    python benchmarks/traffic.py [--sizes 8,16,32] [--kinds dump,pass,corridors,crossing]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from cams.net.messages import decode
from cams.net.record import read_recording
from cams.tools.crowds import KINDS, crowd


def run(mission: Path, out: Path, ghost: bool, per_process: int) -> dict:
    """One ``cams run``: its summary, with the deadlock events counted."""
    env = {**os.environ, "CAMS_TRAFFIC": "ghost" if ghost else "on"}
    args = [sys.executable, "-m", "cams.cli", "run", str(mission), "--out", str(out), "--speed"]
    args += ["max", "--quiet", "--robots-per-process", str(per_process)]
    subprocess.run(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    summary = json.loads((out / "summary.json").read_text())
    summary["deadlocks"] = sum(
        1
        for rec in read_recording(out)
        if rec.payload is not None
        and rec.key.endswith("/event")
        and decode("event", rec.payload).event == "deadlock"
    )
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="8,16,32")
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(
        f"{'mission':<16}{'result':<11}{'contacts':>9}{'deadlocks':>10}"
        f"{'ghost contacts':>15}{'makespan':>10}{'ghosts':>8}{'ratio':>7}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for kind in args.kinds.split(","):
            for n in map(int, args.sizes.split(",")):
                mission = Path(tmp) / f"{kind}-{n}.toml"
                mission.write_text(crowd(kind, n, args.seed))
                per = 1 if n <= 8 else 8
                solid = run(mission, Path(tmp) / f"{kind}-{n}-solid", False, per)
                ghost = run(mission, Path(tmp) / f"{kind}-{n}-ghost", True, per)
                ratio = solid["sim_time"] / ghost["sim_time"] if ghost["sim_time"] else math.nan
                print(
                    f"{kind + '-' + str(n):<16}{solid['result']:<11}{solid['collisions']:>9}"
                    f"{solid['deadlocks']:>10}{ghost['collisions']:>15}"
                    f"{solid['sim_time']:>9.1f}s{ghost['sim_time']:>7.1f}s{ratio:>7.2f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
