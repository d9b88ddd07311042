"""``cams host``: several robot nodes in one process, each with its own session and token.

Like a ROS 2 component container with a single-threaded executor: the robots of
a host share one process (its imports, the planner's compiled kernels), one
receiving subscription for what every robot hears (:class:`cams.net.fanout.Fanout`)
and one loop that steps them in turn (:meth:`Host.run`), but each node keeps its
own zenoh session and liveliness token, and fails on its own: a node that raises
ends alone, its token going with its session. The loop resumes each node's
coroutine (:meth:`cams.runtime.robot_process.RobotProcess.serve`) until it waits
for the bus, and sleeps until any of the host's buses hears something (a bell
they share): a robot steps its tick and acknowledges it without handing the
interpreter's lock to another robot's thread half-way. The price is a single
executor's: a behaviour that blocks (rather than raises) stalls its host's robots.

A signal would strike every robot of the process, so a hosted robot's faults come
by the bus instead: ``cams run`` tells them on ``control/fault`` (as it tells the
wheel faults), again when a DURATION is over, and the host hands the kind to that
robot's :class:`cams.runtime.robot_faults.HostSwitch`. ``kill`` closes the
node's session at once and ends its coroutine; ``hang`` holds it as ``freeze`` does
(the process, and zenoh, go on for the others); ``freeze``, ``mute`` and
``partition`` are what they are in a process of its own.
"""

from __future__ import annotations

import copy
import functools
import logging
import threading
import time
from collections.abc import Mapping, Sequence

from cams.config.mission import Mission
from cams.net.bus import Bus, BusConfig, Inbound, Keys
from cams.net.fanout import Fanout
from cams.net.senders import SenderCheck
from cams.runtime.faults import WHEEL_KINDS, parse_fault
from cams.runtime.robot_faults import HostSwitch, Killed
from cams.runtime.robot_process import (
    CONTROL_TIMEOUT,
    JOIN_TIMEOUT,
    RobotProcess,
    Waits,
    exit_on_sigterm,
    team_keys,
)
from cams.runtime.sanity import Sense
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
        self.bell = threading.Event()  # rung by whatever any of the host's buses hears
        self.switches = {rid: HostSwitch(self.bell) for rid in configs}
        first = next(iter(configs.values()))
        self.fanout = Fanout(keys, first, senders, team_keys(keys), self._observe, self.bell)
        self.nodes: dict[str, RobotProcess] = {}
        self.reasons: dict[str, str] = {}
        for rid, config in configs.items():
            open_bus = functools.partial(Bus, keys, config, senders, self.fanout, self.bell)
            node = RobotProcess(mission, rid, open_bus(), copy.deepcopy(performance))
            node.switch, node.reopen = self.switches[rid], open_bus
            node.join_timeout = config.connect_timeout or JOIN_TIMEOUT
            node.control_timeout, node.speed = control_timeout, speed
            self.nodes[rid] = node
        self.sense: Sense = next(iter(self.nodes.values())).sense  # heard only once run() pumps

    def _observe(self, inbound: Inbound) -> None:
        """Check a message's sense once for all the host's robots; strike a told fault."""
        self.sense.vouch(inbound)
        if inbound.kind != "control" or inbound.ident != "fault":
            return
        try:
            fault = parse_fault(getattr(inbound.message, "reason", ""))
        except ValueError:
            return
        if fault.robot in self.switches and fault.kind not in WHEEL_KINDS:  # those it reads itself
            self.switches[fault.robot].put(fault.kind)

    def run(self) -> dict[str, str]:
        """Step every node in one loop until all have ended; why each ended.

        The thread takes each robot's name while it steps it (log lines say whose).
        """
        serving = {rid: node.serve() for rid, node in self.nodes.items()}
        due = dict.fromkeys(serving, 0.0)
        me = threading.current_thread()
        try:
            while serving:
                self.bell.clear()  # before stepping: what comes meanwhile rings it again
                self.fanout.pump()
                now = time.monotonic()
                for rid in list(serving):
                    if due[rid] > now and not self._ready(rid):
                        continue
                    me.name = rid
                    if (at := self._resume(rid, serving[rid])) is None:
                        del serving[rid], due[rid]
                    else:
                        due[rid] = at
                me.name = "host"
                if serving:  # not a bare wait: the main thread still takes signals
                    self.bell.wait(min(max(min(due.values()) - time.monotonic(), 0.0), 0.5))
        finally:
            for node in self.nodes.values():
                node.close()  # each body at rest first (a node already closed: nothing)
            self.fanout.close()
        return self.reasons

    def _ready(self, rid: str) -> bool:
        """Whether a node has input to take: a message or a fault."""
        return self.nodes[rid].bus.pending() or self.switches[rid].pending()

    def _resume(self, rid: str, serving: Waits[str]) -> float | None:
        """Run one node until it waits: when to resume it, or None once it has ended."""
        try:
            return next(serving)
        except StopIteration as end:
            self.reasons[rid] = end.value
        except Killed:
            self.reasons[rid] = "killed (a kill fault)"
            self.nodes[rid].close(goodbye=False)  # a SIGKILL's stand-in says nothing
            return None
        except Exception as exc:  # one robot's failure is not its host's
            log.exception("robot %s failed", rid)
            self.reasons[rid] = f"failed: {type(exc).__name__}: {exc}"
        self.nodes[rid].close()
        return None


def main(
    mission: Mission,
    configs: Mapping[str, BusConfig],
    performance: Performance | None = None,
    control_timeout: float = CONTROL_TIMEOUT,
    speed: float | None = None,
) -> bool:
    """``cams host``: run the nodes until the mission ends; whether it ended succeeded for each.

    A robot killed by a fault does not count against it: its teammates carried on.
    """
    exit_on_sigterm()
    host = Host(mission, configs, performance, control_timeout, speed)
    reasons = host.run()
    for rid, reason in reasons.items():
        print(f"cams host: robot {rid}: {reason}", flush=True)
    ok = ("control/end: succeeded", "killed")
    return all(r.startswith(ok) for r in reasons.values())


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
