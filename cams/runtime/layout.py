"""Where each process of one ``cams run`` joins the bus: control as the router, or routers apart.

With one router (the default) mission control is the router, as it has always
been: it listens on a loopback endpoint, the robots and the launcher connect to
it, and its zenoh session carries the access-control list of ``--secure``. With
``--routers N`` (N >= 2) N ``cams router`` processes listen on loopback and
link to each other; control, the robots and the launcher are clients that know
all of them. The robots' lists are rotated so that they spread over the routers
(robot i starts on router i mod N, control on the first), and the loss of any one
router is a move to the next for the clients that were on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from cams.config.mission import Mission
from cams.net.bus import free_endpoint
from cams.runtime.faults import Fault

ROUTER = "router.{}"  # process and log name; a '.' is never in a robot id
ROUTER_KINDS = ("kill", "hang")  # faults a router can take (it has no fault handlers)


@dataclass(frozen=True)
class Layout:
    """The loopback endpoints of one run: control's when it routes, else the routers'."""

    control: str | None
    routers: tuple[str, ...] = ()

    @classmethod
    def loopback(cls, routers: int, *, tls: bool = False) -> Layout:
        """Free loopback endpoints for ``routers`` routers (1: control is the router)."""
        if routers < 1:
            raise ValueError(f"--routers expects a number >= 1, found {routers}")
        proto = "tls/" if tls else "tcp/"
        if routers == 1:
            return cls(control=free_endpoint().replace("tcp/", proto))
        return cls(None, tuple(free_endpoint().replace("tcp/", proto) for _ in range(routers)))

    @property
    def names(self) -> list[str]:
        """The routers' process names: router.1 ... router.N."""
        return [ROUTER.format(i + 1) for i in range(len(self.routers))]

    def router_args(self, i: int) -> list[str]:
        """``cams router`` arguments of router i: its endpoint, linked to every other."""
        links = [a for j, ep in enumerate(self.routers) if j != i for a in ("--connect", ep)]
        return ["router", "--listen", self.routers[i], *links]

    def control_args(self) -> list[str]:
        """Control listens as the router, or joins every router (first one first)."""
        if self.control is not None:
            return ["--listen", self.control]
        return [a for ep in self.routers for a in ("--connect", ep)]

    def robot_args(self, i: int) -> list[str]:
        """Robot i connects to control, or to every router starting with router i mod N."""
        return [a for ep in self.connect(i) for a in ("--connect", ep)]

    def connect(self, i: int = 0) -> tuple[str, ...]:
        """What a client connects to, its first choice being router i mod N."""
        if self.control is not None:
            return (self.control,)
        k = i % len(self.routers)
        return self.routers[k:] + self.routers[:k]

    def describe(self) -> str:
        """For the launcher's first line."""
        if self.control is not None:
            return self.control
        return f"{len(self.routers)} routers {', '.join(self.routers)}"


def check_secure(routers: int, secure: bool) -> None:
    """Routers apart from control cannot enforce ``--secure``'s access-control list yet.

    Raises:
        ValueError: both were asked for.
    """
    if routers > 1 and secure:
        raise ValueError(
            f"--routers {routers} with --secure: the access-control list is enforced by "
            "mission control as the router; separate routers do not carry it yet"
        )


def check_faults(mission: Mission, faults: Sequence[Fault], routers: int) -> None:
    """Every fault names a robot of the mission or one of the run's routers (kill or hang).

    Raises:
        ValueError: it does not, said in one line.
    """
    names = [ROUTER.format(i + 1) for i in range(routers)] if routers > 1 else []
    for f in faults:
        if f.robot in names:
            if f.kind not in ROUTER_KINDS:
                raise ValueError(
                    f"--fault {f}: a router takes only {' or '.join(ROUTER_KINDS)}, not {f.kind}"
                )
            continue
        try:
            mission.robot(f.robot)
        except KeyError as exc:
            also = f" or router ({', '.join(names)})" if names else ""
            raise ValueError(f"{exc.args[0]}{also}") from None
