"""The readable end of a run: the summary report, a child's last log lines, meta's reason.

What ``cams run`` prints once its processes are done (:func:`report`), and what
it reads and notes in the run directory while they run: whether every robot has
joined (``meta.json`` says so, :mod:`cams.runtime.mission_control`), and the
reason when a child ended before that.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

from cams.net.record import META, SUMMARY, read_meta


def report(run_dir: Path, wall: float) -> str:
    """The readable summary of a finished run (or why there is none)."""
    path = run_dir / SUMMARY
    try:
        meta = read_meta(run_dir)
    except (OSError, ValueError):
        meta = {}
    truncated = meta.get("truncated") or _full_disk(run_dir)
    if not path.is_file():
        why = f" (the recording is truncated: {truncated})" if truncated else ""
        return f"cams run: no summary was written{why}; see the logs in {run_dir / 'logs'}"
    s = json.loads(path.read_text())
    rate = s["sim_time"] / wall if wall > 0 else math.inf
    lines = [
        f"mission {s['mission']}: {s['result']} at t={s['sim_time']:.1f} s simulated "
        f"({wall:.1f} s wall, {rate:.0f}x real time)",
        f"  reason: {meta.get('reason', 'unknown')}",
        "  tasks:",
    ]
    for t in s["tasks"]:
        span = (
            f"{t['started']:.1f}-{t['finished']:.1f} s"
            if t["finished"] is not None
            else f"started {t['started']:.1f} s"
            if t["started"] is not None
            else "not started"
        )
        state = "done" if t["done"] else f"{100 * t['progress']:.0f}%"
        lines.append(
            f"    {t['id']:<16} {t['behavior']:<14} {state:<5} "
            f"by {t['done_by'] or '-':<10} {span:<18} held by {' -> '.join(t['holders'])}"
        )
    lines.append("  robots:")
    for r in s["robots"]:
        pose = (
            "(" + ", ".join(f"{v:.1f}" for v in r["final_pose"]) + ")" if r["final_pose"] else "-"
        )
        clearance = f"{r['min_clearance']:.2f} m" if r["min_clearance"] is not None else "-"
        apart = r.get("min_separation")
        separation = f"{apart:.2f} m" if apart is not None else "-"
        hits = f"  collisions {r['collisions']}" if r.get("collisions") else ""
        if "min_charge" in r:  # a robot with a battery
            hits += f"  min charge {100 * r['min_charge']:.0f}%  charges {r['charges']}"
        state = "depleted" if r.get("depleted") else "alive" if r["alive"] else "DEAD"
        lines.append(
            f"    {r['id']:<10} {state:<5} "
            f"{r['distance']:7.1f} m {r['energy'] / 1000:8.2f} kJ "
            f"replans {r['replans']:<3} takeovers {r['takeovers']:<3} "
            f"final pose {pose}  min clearance {clearance}  min separation {separation}{hits}"
        )
    faults = [(r["id"], f) for r in s["robots"] for f in r.get("behavior_errors", ())]
    if faults:
        lines.append("  behaviour faults:")
    for rid, f in faults:
        what = (
            f"{f.get('error')}: {f.get('message')} (in {f.get('call')})"
            if f["event"] == "behavior_error"
            else f"step over its {f.get('budget')} s budget ({f.get('wall')} s wall)"
        )
        lines.append(
            f"    {rid} t={f['t']:.1f} s {f.get('task') or '-'} {f.get('behavior')}: {what}"
            f" at {f.get('frame') or '?'}"
        )
    if "collisions" in s:
        lines.append(f"  collisions: {s['collisions']} (contacts between robots' bodies)")
    m = s["messages"]
    lines.append(
        f"  messages: {m['sent']} sent, {m['received']} received, "
        f"{m['dropped_malformed']} malformed dropped, "
        f"{m.get('dropped_unauthorized', 0)} unauthorized dropped"
    )
    if truncated:
        lines.append(f"  recording: TRUNCATED: {truncated}")
    lines.append(f"  run directory: {run_dir}")
    return "\n".join(lines)


def tail(path: Path, n: int) -> list[str]:
    """The last ``n`` lines of a text file (none if it cannot be read)."""
    try:
        with path.open("rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - 64 * 1024))
            text = f.read().decode(errors="replace")
    except OSError:
        return []
    return text.splitlines()[-n:]


def run_meta(run_dir: Path) -> dict[str, Any]:
    """The run's meta.json so far ({} before control has written it, or if unreadable)."""
    try:
        return read_meta(run_dir)
    except (OSError, ValueError):
        return {}


def note_reason(run_dir: Path, reason: str) -> None:
    """Put ``reason`` in meta.json as the run's end, the reason control gave kept beside it."""
    meta = run_meta(run_dir)
    if meta:
        meta["control_reason"] = meta.get("reason")
        meta["reason"] = reason
        with contextlib.suppress(OSError):
            (run_dir / META).write_text(json.dumps(meta, indent=2) + "\n")


def _full_disk(run_dir: Path) -> str | None:
    """Why the run directory's disk cannot take more (None if it still has room)."""
    try:
        free = shutil.disk_usage(run_dir).free
    except OSError:
        return None
    return f"no space left on the disk of {run_dir} ({free} bytes free)" if free < 65536 else None
