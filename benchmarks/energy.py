"""Energy: long seeded missions on batteries, CAMS's energy-feasible ALLIANCE vs a threshold.

Each mission: 16 robots (ATRV-mini scouts on a battery) on a 48 m mars-like
plot with 4 one-slot chargers, 4 robots starting beside each, and 8 surveys
per robot (two points each, somewhere on the plot). The battery is sized so a
robot charges 3 to 5 times over the mission. A stress mission runs the same
plot at 80 times the drain: the model's mass, idle power and charge power are
80 times the scout's (driving, standing and charging all 80 times faster in
energy) on a battery sized as for the other missions, so a charge lasts a
fraction of the metres, with 3 times as many short surveys (one point 4 to 12 m
from a charger) and chargers of 2 slots: that many more visits to a charger,
each with its time to come and go, would overload one slot.

Each mission runs twice with ``cams run --speed max``, in the same run: as
shipped, and with ``CAMS_RECHARGE=threshold``, the peer: no task is refused for
energy; below a charge of 0.2 a robot lets its task go and recharges to
``recharge_to`` (Open-RMF's default ``recharge_threshold``). Prints per mission
and policy: result, robots depleted, the lowest charge of any robot, charges per
robot, and the makespan; then the ratios CAMS / threshold. Targets (issue 30):
0 robots depleted on every seed where the threshold policy depletes any, and a
makespan at most 1.1 x the threshold policy's where both finish.

    python benchmarks/energy.py [--seeds 1,2,3] [--robots 16] [--quick] [--no-stress]

``--quick``: 8 robots, 2 chargers, seed 1 only, 5 surveys each.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
from pathlib import Path

from cams.config.mission import load_mission
from cams.config.schema import ValidationError
from cams.team.offline import StandingRobot
from cams.team.reach import check_energy, task_energy
from cams.world.feasibility import check_feasible

ROOT = Path(__file__).resolve().parent.parent
SCOUT = (ROOT / "robots" / "atrv-mini.toml").read_text()
SIDE = 48.0  # m
RESOLUTION = 0.5


def robot_model(name: str, capacity_kj: float, factor: float) -> str:
    """The scout with a battery, its drain (mass, idle and charge power) scaled by ``factor``."""
    text = SCOUT.replace('name = "atrv-mini"', f'name = "{name}"')
    text = text.replace("mass = 45.0 ", f"mass = {45.0 * factor:g} ")
    text = text.replace("idle_power = 15.0 ", f"idle_power = {15.0 * factor:g} ")
    return text + (
        f"\n[battery]\ncapacity = {capacity_kj:g}\nreserve = 0.1\n"
        f"charge_power = {0.3 * factor:g}\nrecharge_to = 0.9\n"
    )


def mission_text(
    seed: int, robots: int, chargers: int, surveys: int, stress: bool, model: str
) -> str:
    """One seeded mission (see the module docstring)."""
    rng = random.Random(seed * 7919 + (1 if stress else 0))
    cells = int(SIDE / RESOLUTION) + 1
    quarter = SIDE / 4.0
    docks = [(quarter, quarter), (3 * quarter, 3 * quarter), (3 * quarter, quarter)]
    docks = [*docks, (quarter, 3 * quarter)][:chargers]
    out = [
        "[mission]",
        f'id = "energy-{seed}{"-stress" if stress else ""}"',
        f"seed = {seed}",
        "time_limit = 20000.0",
        "tick = 0.1",
        "",
        "[terrain]",
        'generator = "mars"',
        f"size = [{cells}, {cells}]",
        f"resolution = {RESOLUTION}",
        "",
        "[terrain.mars]",
        "relief = 0.6",
        "craters = 0",
        "boulders = 0",
        "",
        "[planner]",
        "alpha1 = 0.01",
        "",
        "[alliance]",
        "theta = 1.0",
        "delta_fast = 5.0",
        "delta_slow = 0.1",
        "tau = 1.0",
        "rho = 2.0",
        "phi = 300.0",
        "psi = 300.0",
        "lambda = 2000.0",
        "",
    ]
    for k, (x, y) in enumerate(docks):
        slots = 2 if stress else 1
        out += ["[[chargers]]", f'id = "dock{k}"', f"at = [{x:g}, {y:g}]", f"slots = {slots}", ""]
    for i in range(robots):
        x, y = docks[i % chargers]
        ring = i // chargers
        angle = 2 * math.pi * ring / max(1, robots // chargers)
        sx, sy = x + 3.0 * math.cos(angle), y + 3.0 * math.sin(angle)
        out += [
            "[[robots]]",
            f'id = "r{i + 1}"',
            f'model = "{model}"',
            f"start = [{sx:.2f}, {sy:.2f}, {angle:.2f}]",
            'behaviors = ["survey"]',
            "",
        ]
    for j in range(robots * surveys):
        if stress:
            x, y = docks[j % chargers]
            r, a = rng.uniform(4.0, 12.0), rng.uniform(0.0, 2 * math.pi)
            points = [(x + r * math.cos(a), y + r * math.sin(a))]
        else:
            points = [(rng.uniform(3.0, SIDE - 3.0), rng.uniform(3.0, SIDE - 3.0)) for _ in "ab"]
        listed = ", ".join(f"[{px:.1f}, {py:.1f}]" for px, py in points)
        out += [
            "[[tasks]]",
            f'id = "s{j + 1}"',
            'behavior = "survey"',
            f"params = {{ points = [{listed}] }}",
            "",
        ]
    return "\n".join(out)


def sized(path: Path, model: str, models: Path, factor: float) -> float:
    """kJ of a battery for the mission at ``path``: 3 to 5 charges a robot, every task fits one.

    Each task's energy from its cheapest charger and back (:func:`task_energy`);
    the wait for a charge there grows with the battery, so the size is found by
    a few rounds from a guess, ``model`` written with each.
    """
    kj = 10.0 * factor
    for _ in range(4):
        (models / f"{model}.toml").write_text(robot_model(model, kj, factor))
        mission = load_mission(path)
        robot, docks = StandingRobot(mission, mission.robots[0].id), mission.file.chargers
        needs = [
            min(task_energy(robot, t, (c.at[0], c.at[1], 0.0), mission) for c in docks)
            for t in mission.tasks
        ]
        per_robot = sum(needs) / len(mission.robots)
        kj = max(1.15 * max(needs) / 0.9, per_robot / 4.0) / 1000.0
    (models / f"{model}.toml").write_text(robot_model(model, kj, factor))
    return kj


def run(mission: Path, out: Path, policy: str, env: dict[str, str]) -> dict:
    """One ``cams run``: its summary."""
    env = {**os.environ, **env, "CAMS_RECHARGE": policy}
    args = [sys.executable, "-m", "cams.cli", "run", str(mission), "--out", str(out)]
    args += ["--speed", "max", "--quiet", "--robots-per-process", "4"]
    subprocess.run(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return json.loads((out / "summary.json").read_text())


def row(name: str, policy: str, s: dict) -> tuple[str, dict]:
    robots = s["robots"]
    depleted = sum(r["depleted"] for r in robots)
    lowest = min(r["min_charge"] for r in robots)
    charges = sum(r["charges"] for r in robots) / len(robots)
    done = sum(t["done"] for t in s["tasks"])
    text = (
        f"{name:<18}{policy:<11}{s['result']:<11}{done:>4}/{len(s['tasks']):<4}{depleted:>9}"
        f"{lowest:>9.3f}{charges:>9.1f}{s['sim_time']:>10.1f}"
    )
    return text, {"depleted": depleted, "ok": s["result"] == "succeeded", "t": s["sim_time"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--robots", type=int, default=16)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--no-stress", action="store_true")
    parser.add_argument("--keep", type=Path, help="write missions and runs here, and keep them")
    args = parser.parse_args()
    robots, chargers, surveys = args.robots, 4, 8
    seeds = [int(s) for s in args.seeds.split(",")]
    if args.quick:
        robots, chargers, surveys, seeds = 8, 2, 5, seeds[:1]
    print(f"{robots} robots, {chargers} chargers, {surveys} surveys each")
    print(
        f"{'mission':<18}{'policy':<11}{'result':<11}{'done':>9}{'depleted':>9}"
        f"{'lowest':>9}{'charges':>9}{'makespan':>10}"
    )
    verdicts = []
    with tempfile.TemporaryDirectory() as scratch:
        tmp = str(args.keep) if args.keep else scratch
        Path(tmp).mkdir(parents=True, exist_ok=True)
        models = Path(tmp) / "models"
        models.mkdir()
        env = {"CAMS_ROBOT_PATH": str(models)}
        os.environ["CAMS_ROBOT_PATH"] = str(models)  # for the validation below
        cases = [(seed, False) for seed in seeds] + [
            (seed, True) for seed in ([] if args.no_stress else seeds[:1])
        ]
        for seed, stress in cases:
            model = "scout-80" if stress else "scout-e"
            count = surveys * (3 if stress else 1)
            name = f"seed {seed}" + (" 80x" if stress else "")
            path = Path(tmp) / f"{name.replace(' ', '-')}.toml"
            path.write_text(mission_text(seed, robots, chargers, count, stress, model))
            kj = sized(path, model, models, 80.0 if stress else 1.0)
            print(f"{name:<18}battery {kj:.1f} kJ")
            try:
                mission = load_mission(path)
                check_feasible(mission)
                check_energy(mission)
            except ValidationError as exc:
                print(f"{name:<18}invalid: {exc.problems[0]}")
                continue
            results = {}
            for policy in ("feasible", "threshold"):
                out = Path(tmp) / f"{path.stem}-{policy}"
                text, results[policy] = row(name, policy, run(path, out, policy, env))
                print(text, flush=True)
            cams, peer = results["feasible"], results["threshold"]
            ratio = cams["t"] / peer["t"] if cams["ok"] and peer["ok"] else math.nan
            safe = cams["depleted"] == 0 or peer["depleted"] == 0
            fast = math.isnan(ratio) or ratio <= 1.1
            verdicts.append(safe and fast)
            print(
                f"{'':<18}ratio CAMS / threshold: depleted {cams['depleted']} vs "
                f"{peer['depleted']}, makespan {ratio:.3f}  "
                f"{'targets met' if safe and fast else 'target missed'}"
            )
    print(f"{sum(verdicts)} of {len(verdicts)} missions meet both targets")


if __name__ == "__main__":
    main()
