"""Fleet scale: generated missions of 4 to 64 robots, whole `cams run --speed max` each.

For each size prints simulated/wall for the clock loop (control/start to
control/end, from the recording) and for the whole run, start-up (launch to
control/start), peak RSS per robot (VmHWM) and in total, the largest
proportional share (Pss) per robot and their sum, bus messages sent and
received per tick, and the CPU time of all the run's processes per tick. A
process of several robots (``--robots-per-process``) counts its memory shared
evenly among them. Targets (issue 16, 2 cores): 32 robots >= 10x
real time for the whole run, 64 robots finish at >= 4x, <= 100 MB per robot,
start-up of 32 robots <= 10 s, messages per tick linear in the robots.

Each size runs once per ``--per-process`` value; the first (default ``auto``,
``cams run``'s own choice) is the peer the others' speed-ups are compared with.
With several values, each mission's line "auto vs the best fixed layout" gives
the default's whole-run speed against the fastest fixed one of the same run
(target, issue 36: >= 1/1.1, i.e. within 1.1 x). ``--mission FILE`` (repeatable)
runs those mission files instead of generated fleets.

    python benchmarks/scale.py [--sizes 4,8,16,32,64] [--per-process auto,1,16] [--mission F]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cams.config.mission import load_mission
from cams.net.record import read_recording
from cams.tools.fleet import fleet_mission

ROOT = Path(__file__).resolve().parent.parent


def mission_pids(mission: Path) -> dict[int, list[bytes]]:
    """This run's processes (their command line names the mission file): pid, its words."""
    out = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").split()  # a title or argv
        except OSError:
            continue
        if str(mission).encode() in cmd:
            out[int(proc.name)] = cmd
    return out


def robot_pids(procs: dict[int, list[bytes]]) -> dict[int, int]:
    """The robot and host processes of ``procs`` (mission_pids), each with its robot count."""
    out = {}
    for pid, cmd in procs.items():
        if b"robot" in cmd:
            out[pid] = 1
        elif b"host" in cmd and b"--ids" in cmd:
            out[pid] = len(cmd[cmd.index(b"--ids") + 1].split(b","))
    return out


def memory_mb(pid: int) -> tuple[float, float] | None:
    """(VmHWM, Pss) of a live process in MB (None once it is gone).

    VmHWM, the peak resident set, counts every page the process maps, also those
    it shares with the other robots forked from the same warm server
    (``cams.runtime.forkserver``); Pss divides each shared page among its sharers,
    so the robots' Pss add up to what the fleet really holds.
    """
    try:
        hwm = _field(Path(f"/proc/{pid}/status"), "VmHWM:")
        pss = _field(Path(f"/proc/{pid}/smaps_rollup"), "Pss:")
    except OSError:
        return None
    return (hwm, pss) if hwm is not None and pss is not None else None


def _field(path: Path, name: str) -> float | None:
    """A ``NAME: <kB> kB`` line of a /proc file, in MB."""
    for line in path.read_text().splitlines():
        if line.startswith(name):
            return int(line.split()[1]) / 1024.0
    return None


def cpu_s(pid: int) -> float | None:
    """CPU seconds (user and system) a live process has used so far (None once it is gone).

    Steadier than wall time on a machine whose speed drifts with its neighbours'.
    """
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(source: int | Path, per_process: str) -> dict[str, float | int | str]:
    """One whole ``cams run --speed max`` of a generated fleet of ``source`` robots, or a file."""
    with tempfile.TemporaryDirectory() as tmp:
        if isinstance(source, Path):
            path = source.resolve()
        else:
            path = Path(tmp) / f"fleet-{source}.toml"
            path.write_text(fleet_mission(source))
        mission = load_mission(path)
        robots = len(mission.robots)
        out = Path(tmp) / "run"
        t0 = time.time()
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "cams.cli",
                "run",
                str(path),
                "--speed",
                "max",
                "--quiet",
                "--out",
                str(out),
                "--robots-per-process",
                per_process,
            ],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
        )
        peaks: dict[int, float] = {}  # per robot: its process's peak over its robots
        shares: dict[int, float] = {}  # the largest Pss seen per robot, likewise
        hosted: dict[int, int] = {}
        cpu: dict[int, float] = {}  # per process naming the mission: CPU seconds last seen
        while proc.poll() is None:
            procs = mission_pids(path)
            for pid in procs:
                cpu[pid] = cpu_s(pid) or cpu.get(pid, 0.0)
            for pid, n in robot_pids(procs).items():
                got = memory_mb(pid)
                if got is not None:
                    hosted[pid] = n
                    peaks[pid] = max(peaks.get(pid, 0.0), got[0] / n)
                    shares[pid] = max(shares.get(pid, 0.0), got[1] / n)
            time.sleep(0.5)  # VmHWM is a high-water mark; Pss is sampled (it only grows here)
        wall = time.time() - t0
        summary = json.loads((out / "summary.json").read_text())
        stamps = {
            r.key.rsplit("/", 1)[-1]: r.received
            for r in read_recording(out)
            if "/control/" in r.key
        }
    loop = stamps["end"] - stamps["start"]
    ticks = summary["sim_time"] / mission.file.mission.tick
    return {
        "mission": mission.id,
        "robots": robots,
        "per_process": per_process,
        "result": summary["result"],
        "sim_s": summary["sim_time"],
        "whole_x": summary["sim_time"] / wall,
        "loop_x": summary["sim_time"] / loop,
        "startup_s": stamps["start"] - t0,
        "rss_robot_mb": max(peaks.values()) if peaks else float("nan"),
        "rss_total_mb": sum(peaks[pid] * hosted[pid] for pid in peaks),
        "pss_robot_mb": max(shares.values()) if shares else float("nan"),
        "pss_total_mb": sum(shares[pid] * hosted[pid] for pid in shares),
        "cpu_ms_per_tick": 1e3 * sum(cpu.values()) / ticks if ticks else float("nan"),
        "msgs_per_tick": summary["messages"]["sent"] / ticks if ticks else float("nan"),
        "received_per_tick": summary["messages"]["received"] / ticks if ticks else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="4,8,16,32,64", help="robot counts, multiples of 4")
    ap.add_argument(
        "--per-process",
        default="auto",
        help="layouts to compare (auto or robots per process), the first being the peer "
        "(e.g. auto,1,16)",
    )
    ap.add_argument(
        "--mission",
        action="append",
        type=Path,
        default=[],
        help="a mission file to run instead of the generated sizes (repeatable)",
    )
    ap.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="runs of each layout, taken in turn; the comparisons use each layout's median",
    )
    args = ap.parse_args()
    sources: list[int | Path] = list(args.mission) or [int(s) for s in args.sizes.split(",")]
    ways = args.per_process.split(",")
    rows = []
    for source in sources:  # each row as soon as it is measured: a 64-robot run takes minutes
        mine: dict[str, list[dict]] = {way: [] for way in ways}
        for _ in range(args.rounds):
            for way in ways:
                rows.append(run(source, way))
                mine[way].append(rows[-1])
                if len(rows) == 1:
                    print(" | ".join(rows[0]), flush=True)
                print(" | ".join(_cell(v) for v in rows[-1].values()), flush=True)
        med = {way: {k: _median(runs, k) for k in RATIOS} for way, runs in mine.items()}
        name = mine[ways[0]][0]["mission"]
        for way in ways[1:]:
            print(
                f"{name}, {way} per process vs {ways[0]} (medians of {args.rounds}): "
                + ", ".join(f"{k} x{med[way][k] / med[ways[0]][k]:.2f}" for k in RATIOS),
                flush=True,
            )
        fixed = [way for way in ways if way != "auto"]
        if "auto" in ways and fixed:
            best = max(fixed, key=lambda way: med[way]["whole_x"])
            print(
                f"{name}: auto vs the best fixed layout ({best} per process): whole run "
                f"x{med['auto']['whole_x'] / med[best]['whole_x']:.2f} (target >= 0.91)",
                flush=True,
            )
    singles = [r for r in rows if r["per_process"] == ways[0]]
    base = singles[0]
    for r in singles[1:]:
        print(
            f"{r['robots']} vs {base['robots']} robots: messages per tick x"
            f"{float(r['msgs_per_tick']) / float(base['msgs_per_tick']):.2f} sent, x"
            f"{float(r['received_per_tick']) / float(base['received_per_tick']):.2f} received, "
            f"for robots x{float(r['robots']) / float(base['robots']):.0f}"
        )


RATIOS = ("whole_x", "loop_x", "cpu_ms_per_tick", "pss_robot_mb")


def _median(runs: list[dict], key: str) -> float:
    return float(statistics.median(float(r[key]) for r in runs))


def _cell(value: float | int | str) -> str:
    return f"{value:.2f}" if isinstance(value, float) else str(value)


if __name__ == "__main__":
    main()
