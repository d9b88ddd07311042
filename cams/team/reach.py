"""Whether every task can be done on one battery: the energy half of ``cams validate``.

A task that only robots with a battery may do must fit in one full battery for
at least one of them: from some charger, the task's energy (the behaviour's
``energy``, planned on the robot's prior map as its estimate is) and the way
from the task's end to the nearest charger, within the charge above
``reserve``. Otherwise no robot could ever take it without being stranded, and
validation names the task with the numbers. Reachability itself (of chargers,
of task points) is :mod:`cams.world.feasibility`'s.
"""

from __future__ import annotations

import math
from typing import Any

from cams.config.mission import Mission, TaskSpec
from cams.config.params import task_points
from cams.config.registry import load_behavior
from cams.config.schema import Problems, ValidationError
from cams.team.estimate import travel
from cams.team.offline import StandingRobot
from cams.world.battery import KILO
from cams.world.terrain import terrain_from_mission


def full_charge(model: Any) -> float:
    """Seconds a charger takes from ``reserve`` to ``recharge_to`` (less idle power)."""
    b = model.battery
    span = (b.recharge_to - b.reserve) * b.capacity * KILO
    return float(span / (b.charge_power * KILO - model.power.idle_power))


def home_energy(robot: Any, point: Any, mission: Mission) -> float:
    """Joules from ``point`` to the nearest charger ``robot`` reaches, waiting there included.

    The way with idle power over it, and idle power over one full charge's wait
    (a slot a teammate may hold when it comes), as the robot node reckons it.
    """
    model = robot.model
    best = math.inf
    for c in mission.file.chargers:
        leg = travel(robot, model, point, c.at)
        if leg.reached:
            best = min(best, leg.joules + model.power.idle_power * leg.seconds)
    return best + model.power.idle_power * full_charge(model)


def task_energy(robot: Any, task: TaskSpec, pose: Any, mission: Mission) -> float:
    """Joules for ``robot`` to do ``task`` from ``pose`` and reach a charger from its end."""
    behavior = load_behavior(task.behavior)()
    behavior.setup(robot)
    points = [p for _, p in task_points(task)]
    end = points[-1] if points else pose
    return float(behavior.energy(task, pose, robot.model)) + home_energy(robot, end, mission)


def check_energy(mission: Mission) -> None:
    """Raise ValidationError naming each task no robot can do on a full battery."""
    if not mission.file.chargers:
        return
    problems = Problems(mission.path)
    terrain = terrain_from_mission(mission)
    handles: dict[str, StandingRobot] = {}  # one per model: the same map, the same answers
    for i, task in enumerate(mission.tasks):
        capable = [r for r in mission.robots if task.behavior in r.behaviors]
        if not capable or any(mission.model_of(r.id).battery is None for r in capable):
            continue
        best: tuple[float, float, str, str] | None = None  # (short by, need, robot, charger)
        for r in capable:
            if r.model not in handles:
                handles[r.model] = StandingRobot(mission, r.id, terrain)
            robot = handles[r.model]
            battery = robot.model.battery
            assert battery is not None
            spare = (1.0 - battery.reserve) * battery.capacity * KILO
            for c in mission.file.chargers:
                need = task_energy(robot, task, (c.at[0], c.at[1], 0.0), mission)
                if best is None or need - spare < best[0]:
                    best = (need - spare, need, r.id, c.id)
        if best is not None and best[0] > 0.0:
            short, need, rid, cid = best
            model = mission.model_of(rid)
            assert model.battery is not None
            problems.add(
                f"tasks[{i}]",
                f"no robot can do task {task.id!r} and reach a charger again on a full battery: "
                f"the best, {rid} (model {model.name}) from charger {cid!r}, needs "
                f"{need / KILO:.1f} kJ, and a full battery holds "
                f"{(need - short) / KILO:.1f} kJ above its reserve "
                f"({model.battery.capacity:g} kJ, reserve {model.battery.reserve:g})",
            )
    if problems.lines:
        raise ValidationError(problems.lines)
