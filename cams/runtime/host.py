"""``cams host``: several robot nodes in one process, each with its own session and token.

Like a ROS 2 component container: the robots of a host share one process (its
imports, the planner's compiled kernels) and one receiving subscription for what
every robot hears (:class:`cams.net.fanout.Fanout`), but each node keeps its own
zenoh session, liveliness token and thread, and fails on its own: a node that
raises ends alone, its token going with its session.

A signal would strike every robot of the process, so a hosted robot's faults come
by the bus instead: ``cams run`` tells them on ``control/fault`` (as it tells the
wheel faults), again when a DURATION is over, and the host hands the kind to that
robot's :class:`cams.runtime.robot_faults.ThreadSwitch`. ``kill`` closes the
node's session at once and ends its thread; ``hang`` blocks it as ``freeze`` does
(the process, and zenoh, go on for the others); ``freeze``, ``mute`` and
``partition`` are what they are in a process of its own.
"""

from __future__ import annotations

import copy
import functools
import logging
import threading
from collections.abc import Mapping, Sequence

from cams.config.mission import Mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.fanout import Fanout
from cams.net.senders import SenderCheck
from cams.runtime.faults import WHEEL_KINDS, parse_fault
from cams.runtime.robot_faults import Killed, ThreadSwitch
from cams.runtime.robot_process import CONTROL_TIMEOUT, JOIN_TIMEOUT, RobotProcess, team_keys
from cams.team.learning import Performance

log = logging.getLogger("cams.host")


class Host:
    """The nodes of one host process, the fan-out they hear through, and their faults."""

    def __init__(
        self,
        mission: Mission,
        configs: Mapping[str, BusConfig],
        performance: Performance | None = None,
        control_timeout: float = CONTROL_TIMEOUT,
        speed: float | None = None,
    ):
        """``configs``: each hosted robot's bus; the first robot's also carries the fan-out."""
        keys = Keys(mission.id)
        senders = SenderCheck(r.id for r in mission.robots)
        self.switches = {rid: ThreadSwitch() for rid in configs}
        first = next(iter(configs.values()))
        self.fanout = Fanout(keys, first, senders, team_keys(keys), self._strike)
        self.nodes: dict[str, RobotProcess] = {}
        self.reasons: dict[str, str] = {}
        for rid, config in configs.items():
            open_bus = functools.partial(Bus, keys, config, senders, self.fanout)
            node = RobotProcess(mission, rid, open_bus(), copy.deepcopy(performance))
            node.switch, node.reopen = self.switches[rid], open_bus
            node.join_timeout = config.connect_timeout or JOIN_TIMEOUT
            node.control_timeout, node.speed = control_timeout, speed
            self.nodes[rid] = node

    def _strike(self, inbound: Inbound) -> None:
        """On the fan-out thread: hand a told fault's kind to its robot's switch."""
        if inbound.kind != "control" or inbound.ident != "fault":
            return
        try:
            fault = parse_fault(getattr(inbound.message, "reason", ""))
        except ValueError:
            return
        if fault.robot in self.switches and fault.kind not in WHEEL_KINDS:  # those it reads itself
            self.switches[fault.robot].put(fault.kind)

    def _serve(self, rid: str) -> None:
        node = self.nodes[rid]
        try:
            self.reasons[rid] = node.run()
        except Killed:
            self.reasons[rid] = "killed (a kill fault)"
        except Exception as exc:  # one robot's failure is not its host's
            log.exception("robot %s failed", rid)
            self.reasons[rid] = f"failed: {type(exc).__name__}: {exc}"
        finally:
            node.bus.close()

    def run(self) -> dict[str, str]:
        """Serve every node on a thread of its own until all have ended; why each ended."""
        threads = [
            threading.Thread(target=self._serve, args=(rid,), name=rid) for rid in self.nodes
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            while thread.is_alive():
                thread.join(0.5)  # not a bare join: the main thread still takes signals
        self.fanout.close()
        return self.reasons


def main(
    mission: Mission,
    configs: Mapping[str, BusConfig],
    performance: Performance | None = None,
    control_timeout: float = CONTROL_TIMEOUT,
    speed: float | None = None,
) -> bool:
    """``cams host``: run the nodes until the mission ends; whether control ended each one."""
    host = Host(mission, configs, performance, control_timeout, speed)
    reasons = host.run()
    for rid, reason in reasons.items():
        print(f"cams host: robot {rid}: {reason}", flush=True)
    return all(r.startswith("control/end") or r.startswith("killed") for r in reasons.values())


def ids_of(text: str, mission: Mission) -> Sequence[str]:
    """The robot ids of ``--ids a,b,c``, each of the mission and each once.

    Raises:
        ValueError: one is not the mission's, is repeated, or none is given.
    """
    ids = [i.strip() for i in text.split(",") if i.strip()]
    if not ids:
        raise ValueError(f"--ids expects robot ids separated by commas, found {text!r}")
    for rid in ids:
        mission.robot(rid)  # KeyError naming the mission's robots
    if len(set(ids)) != len(ids):
        raise ValueError(f"--ids {text!r}: a robot is named twice")
    return ids
