"""One recorded run, loaded for the report: meta, recording by kind, summary, mission.

A run whose processes crashed has a torn log and no summary; the summary is then
rebuilt by mission control's own ledger (:class:`cams.runtime.ledger.TaskLedger`,
:class:`cams.runtime.ledger.RobotEntry`) and marked incomplete.
"""

from __future__ import annotations

import gc
import json
from collections import defaultdict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cams.config.mission import Mission, load_mission
from cams.config.schema import ValidationError
from cams.motion.segments import COLUMNS
from cams.motion.trajectory import Trajectory, TrajectoryError
from cams.net import messages
from cams.net.bus import Inbound, Keys
from cams.net.messages import (
    Activity,
    Control,
    Event,
    MalformedMessage,
    Obstacles,
    Plan,
    Progress,
    State,
)
from cams.net.record import SUMMARY, Record, read_meta, read_recording
from cams.net.senders import SenderCheck
from cams.runtime.contact import Contacts
from cams.runtime.ledger import RobotEntry, TaskLedger
from cams.runtime.sanity import Sense

#: A complete run's states kept per robot at most: every k-th, and the last (each one
#: is still decoded and checked, so a malformed one is counted). The figures draw no
#: more points than this; a run without its summary keeps every state, to rebuild it.
MOST_STATES = 1000


class ReportError(ValueError):
    """A run directory the report cannot be made from; the message says why."""


@dataclass
class Run:
    """One recorded run, decoded: messages per robot, the mission and the summary."""

    run_dir: Path
    meta: dict[str, Any]
    mission: Mission
    summary: dict[str, Any]
    complete: bool  # summary.json was written by mission control
    states: dict[str, list[State]] = field(default_factory=lambda: defaultdict(list))
    activities: list[Activity] = field(default_factory=list)
    plans: dict[str, list[Plan]] = field(default_factory=lambda: defaultdict(list))
    events: list[Event] = field(default_factory=list)
    progress: list[Progress] = field(default_factory=list)
    team: list[Activity | Progress] = field(default_factory=list)  # as recorded, for the ledger
    obstacles: list[Obstacles] = field(default_factory=list)
    alive: dict[str, bool] = field(default_factory=dict)  # liveliness per robot until the end
    #: (simulated time of the newest state then, id, came or went) per liveliness change
    tokens: list[tuple[float, str, bool]] = field(default_factory=list)
    #: (simulated time of the newest state then, command, message) per control message
    controls: list[tuple[float, str, Control]] = field(default_factory=list)
    malformed: int = 0
    records: int = 0


def load_run(run_dir: str | Path) -> Run:
    """Decode a run directory; rebuild the summary from the log if the run crashed.

    Raises:
        ReportError: no meta.json or recording, or the mission file cannot be loaded.
    """
    run_dir = Path(run_dir)
    try:
        meta = read_meta(run_dir)
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{run_dir}: not a run directory (meta.json: {exc})") from None
    mission = mission_of_run(run_dir, meta)
    keys = Keys(mission.id)
    run = Run(run_dir, meta, mission, {}, complete=False)
    summary = run_dir / SUMMARY
    with _collector_paused():
        try:
            records = list(read_recording(run_dir))
        except FileNotFoundError as exc:
            raise ReportError(str(exc)) from None
        kinds = [_kind_of(keys, rec.key) for rec in records]
        keep = _kept_states(kinds) if summary.is_file() else None
        _decode(run, records, kinds, keep)
    if summary.is_file():
        run.summary, run.complete = json.loads(summary.read_text()), True
    else:
        run.summary = rebuilt_summary(run)
    return run


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Python's cyclic collector off while the recording is decoded.

    It would walk every decoded message again and again as hundreds of thousands
    pile up (a 64-robot run: a quarter of the load), yet they hold no cycles.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _decode(
    run: Run,
    records: Sequence[Record],
    kinds: Sequence[tuple[str, str | None] | None],
    keep: set[int] | None,
) -> None:
    """Sort the records into ``run``: decoded, checked as mission control checks them."""
    mission = run.mission
    senders = SenderCheck(r.id for r in mission.robots)
    per_kind: dict[str, list[Any]] = {
        "activity": run.activities,
        "event": run.events,
        "progress": run.progress,
        "obstacles": run.obstacles,
    }
    sense = Sense(mission)
    ended = False  # after control/end robots leave: their tokens going is no death
    now = 0.0  # the newest state's simulated time (a command's own t is the sender's)
    for n, (rec, found) in enumerate(zip(records, kinds, strict=True)):
        run.records += 1
        if found is None:
            run.malformed += 1
            continue
        kind, ident = found
        if rec.payload is None:
            if kind == "alive" and ident is not None:
                run.tokens.append((now, ident, bool(rec.alive)))
                if not ended:
                    run.alive[ident] = bool(rec.alive)
            continue
        ended = ended or (kind == "control" and ident == "end")
        if kind not in ("state", "plan", "control", *per_kind):
            continue
        try:
            msg = messages.decode(kind, rec.payload)
        except MalformedMessage:
            run.malformed += 1
            continue
        if sense.nonsense(Inbound(rec.key, kind, ident, msg, rec.received)) is not None:
            run.malformed += 1  # decodes, but names a robot or task the mission lacks
            continue
        if senders.refusal(rec.key, kind, ident, msg):
            continue  # mission control dropped it too
        if kind == "state" and keep is not None and n not in keep:
            continue  # decimated (checked all the same: a malformed one is counted)
        if isinstance(msg, Activity | Progress):
            run.team.append(msg)
        if isinstance(msg, Control):
            run.controls.append((now, ident or "", msg))
        elif isinstance(msg, State):
            now = max(now, msg.t)
            run.states[msg.robot].append(msg)
        elif isinstance(msg, Plan):
            run.plans[msg.robot].append(msg)
        else:
            per_kind[kind].append(msg)


def _kind_of(keys: Keys, key: str) -> tuple[str, str | None] | None:
    """(kind, id) of a recorded key, None if it is none of the mission's."""
    try:
        return keys.kind_of(key)
    except ValueError:
        return None


def _kept_states(kinds: Sequence[tuple[str, str | None] | None]) -> set[int]:
    """Which state records to keep: of a robot's n, every ceil(n / MOST_STATES)-th, the last."""
    where: dict[str | None, list[int]] = defaultdict(list)
    for n, found in enumerate(kinds):
        if found is not None and found[0] == "state":
            where[found[1]].append(n)
    keep: set[int] = set()
    for records in where.values():
        step = -(-len(records) // MOST_STATES)
        keep.update(records[::step])
        keep.add(records[-1])
    return keep


def mission_of_run(run_dir: Path, meta: dict[str, Any]) -> Mission:
    """The mission named in meta.json (as recorded, or relative to the run directory)."""
    name = meta.get("mission_file")
    if not name:
        raise ReportError(f"{run_dir}/meta.json names no mission_file")
    candidates = [Path(name), run_dir / name]
    for path in candidates:
        if path.is_file():
            try:
                return load_mission(path)
            except ValidationError as exc:
                raise ReportError(f"{path}: invalid mission: {'; '.join(exc.problems)}") from None
    raise ReportError(f"{run_dir}: mission file {name!r} of this run is not found")


def rebuilt_summary(run: Run) -> dict[str, Any]:
    """summary.json as mission control would have written it, from the recorded messages.

    A robot counts as alive at the end if its liveliness token was there when
    ``control/end`` was recorded, or if its states reached the last recorded tick
    (it left with the end, whichever of the two was recorded first).
    """
    ledger = TaskLedger(run.mission)
    for message in run.team:
        ledger.take(message)
    times = [s[-1].t for s in run.states.values() if s]
    end = max(times, default=0.0)
    contacts = rebuilt_contacts(run)
    robots = []
    for r in run.mission.robots:
        states = run.states.get(r.id, [])
        alive = run.alive.get(r.id, False) or (bool(states) and states[-1].t >= end)
        entry = RobotEntry(r.id, alive=alive, collisions=contacts.collisions(r.id))
        entry.min_separation = contacts.min_separation(r.id)
        for s in states:
            entry.update(s)
            ledger.held(s)
        robots.append(entry.summary())
    return {
        "mission": run.mission.id,
        "result": "incomplete",
        "sim_time": end,
        "tasks": ledger.summary(),
        "robots": robots,
        "collisions": contacts.count,
        "messages": None,
    }


def rebuilt_contacts(run: Run) -> Contacts:
    """Closest approaches from the recorded states tick by tick; contacts from the events."""
    m = run.mission
    contacts = Contacts({r.id: m.model_of(r.id).geometry.footprint_radius for r in m.robots})
    ticks: dict[int, dict[str, State]] = defaultdict(dict)
    for states in run.states.values():
        for s in states:
            ticks[s.tick][s.robot] = s
    for tick in sorted(ticks):
        contacts.update(ticks[tick].values(), count=False)
    for e in run.events:
        contacts.recorded(e)
    return contacts


# ---------------------------------------------------------------- trajectories
def plan_trajectory(plan: Plan) -> Trajectory:
    """The trajectory of a plan message, whose rows are maps keyed by the table's COLUMNS."""
    return Trajectory.from_records([[row[c] for c in COLUMNS] for row in plan.table])


def plan_trajectories(plans: Sequence[Plan]) -> list[Trajectory]:
    """The trajectories of a robot's plans, skipping tables that do not describe one."""
    out = []
    for p in plans:
        try:
            out.append(plan_trajectory(p))
        except (TrajectoryError, KeyError, TypeError):
            continue  # a plan that does not describe a trajectory is left out of the figures
    return out
