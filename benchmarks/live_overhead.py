"""Cost of the live progress view: ``cams run`` with the view against ``--quiet``.

Run: ``python benchmarks/live_overhead.py [--mission FILE] [--repeats N]``.

Each round runs the same seeded mission at ``--speed max`` three ways, in
rotating order so that drift of the machine falls on every mode alike:
``--quiet`` (the peer), the plain log view (stdout a pipe) and the terminal view
(stdout a pseudo-terminal, redrawn 4 times a second). Two ratios against
``--quiet`` (1.00 means no cost; the target is ≥ 0.95, "a few per cent"):

- speed: simulated seconds per wall second, best of the rounds (the best run is
  the one least disturbed by other work on the machine);
- CPU: quiet CPU seconds / view CPU seconds of the whole process tree (launcher,
  control, robots), median of the rounds; on a loaded machine this is the
  steadier measure, as the mission is CPU-bound.
"""

from __future__ import annotations

import argparse
import json
import os
import pty
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODES = ("quiet", "log", "tty")


def _drain(fd: int) -> None:
    """Read a pty master until the child side closes (so the child never blocks)."""
    try:
        while os.read(fd, 65536):
            pass
    except OSError:  # EIO once every slave descriptor is closed
        pass


def _cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run_once(mission: Path, mode: str) -> tuple[float, float, float]:
    """(wall seconds, CPU seconds, simulated seconds) of one ``cams run`` in ``mode``."""
    cpu0 = _cpu()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "cams.cli",
            "run",
            str(mission),
            "--speed",
            "max",
            "--out",
            tmp,
        ] + (["--quiet"] if mode == "quiet" else [])
        t0 = time.monotonic()
        if mode == "tty":
            master, slave = pty.openpty()
            reader = threading.Thread(target=_drain, args=(master,), daemon=True)
            reader.start()
            proc = subprocess.Popen(cmd, cwd=ROOT, stdout=slave, stderr=slave)
            os.close(slave)
            proc.wait()
            reader.join(10)
            os.close(master)
        else:
            proc = subprocess.run(
                cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, check=False
            )
        wall = time.monotonic() - t0
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    return wall, _cpu() - cpu0, float(summary["sim_time"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "quickstart.toml")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    speed: dict[str, list[float]] = {m: [] for m in MODES}
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    for i in range(args.repeats):
        order = MODES[i % 3 :] + MODES[: i % 3]
        for mode in order:
            wall, used, sim = run_once(args.mission, mode)
            speed[mode].append(sim / wall)
            cpu[mode].append(used)
            print(
                f"round {i + 1} {mode:<5} {sim:7.1f} s simulated in {wall:6.2f} s wall "
                f"({sim / wall:6.1f}x), {used:6.2f} s CPU",
                flush=True,
            )
    for mode in ("log", "tty"):
        best = max(speed[mode]) / max(speed["quiet"])
        steady = statistics.median(cpu["quiet"]) / statistics.median(cpu[mode])
        fast, peer = max(speed[mode]), max(speed["quiet"])
        used, base = statistics.median(cpu[mode]), statistics.median(cpu["quiet"])
        print(
            f"live view ({mode}) vs --quiet: speed ratio {best:.3f} (best {fast:.1f}x vs "
            f"{peer:.1f}x), CPU ratio {steady:.3f} (median {used:.2f} s vs {base:.2f} s); "
            f"target >= 0.95"
        )


if __name__ == "__main__":
    main()
