"""Bus benchmarks: fan-in load, codec overhead against raw zenoh, and mission speed.

Run: ``python benchmarks/bus.py`` (all three) or ``--only fanin|codec|mission``.

1. fan-in: 16 robot processes publish state and activity at 20 Hz each to one
   hub (router) for ``--seconds``; the hub reports p50/p99 end-to-end latency
   (send wall time in the payload → receive, same machine clock) and the loss.
2. codec: round trips between two processes on one zenoh session each, in
   alternating blocks: raw zenoh put/subscribe of the encoded bytes (callback
   enqueues, a thread echoes) against cams.net.bus (encode, put, enqueue, decode and
   validate on the node thread, the same at the echo); ratio of the medians of
   one-way latency (target ≤ 1.5).
3. mission: ``cams run missions/quickstart.toml --speed max``; simulated seconds
   per wall second (target ≥ 50).
4. secure: the codec + bus ping-pong over mutual TLS (``cams secure init``
   credentials, mission control's access-control list on the hub) against the same
   over plain tcp, two echo processes side by side, alternating blocks; and the
   quickstart with ``--secure`` against without, alternating. Ratios secure / plain
   (target ≤ 1.3).
"""

from __future__ import annotations

import argparse
import functools
import json
import queue
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from cams.net import messages
from cams.net.bus import CONTROL_ID, PUBLISH_QOS, Bus, BusConfig, Keys, free_endpoint
from cams.net.credentials import issue
from cams.net.messages import Activity, State
from cams.net.record import read_recording

KEYS = Keys("bench")
RAW_PING, RAW_PONG = "bench/raw/ping", "bench/raw/pong"
ROOT = Path(__file__).resolve().parent.parent


def state(robot: str, t: float) -> State:
    return State(
        robot=robot,
        tick=1,
        t=t,
        pose=[1.0, 2.0, 0.3],
        v=0.5,
        omega=0.1,
        wheels=[3.9, 4.1],
        distance=12.3,
        energy=456.7,
        clearance=2.5,
        task="dig-pit",
        replans=1,
        takeovers=0,
        team_sent=50,
        refused=0,
        sent=100,
        received=200,
        dropped=0,
    )


def activity(robot: str, t: float) -> Activity:
    return Activity(
        robot=robot,
        t=t,
        task="dig-pit",
        behavior="excavate",
        progress=0.4,
        motivation={"survey-plot": 0.0, "dig-pit": 12.5, "go-home": 0.0},
    )


# ---------------------------------------------------------------- children
def child_publisher(robot: str, endpoint: str, seconds: float, rate: float) -> None:
    with Bus(KEYS, BusConfig(mode="client", connect=(endpoint,))) as bus:
        bus.subscribe(KEYS.control("go"))
        bus.token(KEYS.alive(robot))
        while (got := bus.poll(30)) is None or got.kind != "control":
            pass
        start = time.monotonic()
        n = int(seconds * rate)
        for i in range(n):
            target = start + i / rate
            while (ahead := target - time.monotonic()) > 0:
                time.sleep(ahead)  # pacing a publisher to its rate
            now = time.time()
            bus.put(KEYS.state(robot), state(robot, now))
            bus.put(KEYS.activity(robot), activity(robot, now))


def child_echo(endpoint: str, security: str = "") -> None:
    """Echo both ways at once: raw bytes on a thread, cams messages on the main thread."""
    config = BusConfig(
        mode="client",
        connect=(endpoint,),
        security=Path(security) if security else None,
        identity="pong" if security else None,  # the ACL lets it write robot/pong/**
    )
    with Bus(KEYS, config) as bus:
        q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        sub = bus.session.declare_subscriber(RAW_PING, lambda s: q.put(s.payload.to_bytes()))
        pub = bus.session.declare_publisher(RAW_PONG, **PUBLISH_QOS)

        def raw_echo() -> None:
            while (payload := q.get()) != b"stop":
                pub.put(payload)

        thread = threading.Thread(target=raw_echo, daemon=True)
        thread.start()
        bus.subscribe(KEYS.state("ping"))
        bus.subscribe(KEYS.control("stop"))
        bus.token(KEYS.alive("pong"))
        pong = KEYS.state("pong")  # the raw echo's key is a constant too
        while (got := bus.poll()) is not None and got.kind == "state":
            bus.put(pong, got.message)
        thread.join(10)
        sub.undeclare()
        pub.undeclare()


def spawn(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, __file__, *args], cwd=ROOT)


def stop_all(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


# ---------------------------------------------------------------- benchmarks
def fanin(robots: int, rate: float, seconds: float) -> dict[str, float]:
    ep = free_endpoint()
    ids = [f"r{i:02d}" for i in range(robots)]
    procs = [spawn("--child-publisher", r, ep, str(seconds), str(rate)) for r in ids]
    try:
        with Bus(KEYS, BusConfig(mode="router", listen=(ep,))) as hub:
            hub.subscribe(KEYS.state())
            hub.subscribe(KEYS.activity())
            hub.watch_liveliness(KEYS.alive())
            alive: set[str] = set()
            while len(alive) < robots:
                got = hub.poll(60)
                if got is None:
                    raise RuntimeError(f"only {len(alive)} of {robots} publishers joined")
                if got.kind == "alive" and got.alive:
                    alive.add(got.ident or "")
            time.sleep(0.5)  # let the joined clients' subscriptions settle before go
            hub.put(KEYS.control("go"), messages.Control(sender="hub", t=0.0, reason=""))
            expected = robots * int(seconds * rate) * 2
            latencies: list[float] = []
            deadline = time.monotonic() + seconds + 30
            while len(latencies) < expected and time.monotonic() < deadline:
                got = hub.poll(1.0)
                if got is not None and got.kind in ("state", "activity"):
                    latencies.append(got.received - got.message.t)
    finally:
        stop_all(procs)
    latencies.sort()
    return {
        "robots": robots,
        "rate_hz": rate,
        "expected": expected,
        "received": len(latencies),
        "lost": expected - len(latencies),
        "p50_ms": 1e3 * latencies[len(latencies) // 2],
        "p99_ms": 1e3 * latencies[int(0.99 * (len(latencies) - 1))],
    }


def codec(rounds: int, block: int = 25) -> dict[str, float]:
    """Ping-pong the same state both ways, in alternating short blocks.

    The machine's load drifts (other jobs share its two cores), so the ratio is
    taken per pair of neighbouring blocks and the median of those is reported.
    """
    msg = state("ping", 0.0)
    payload = messages.encode(msg)
    ep = free_endpoint()
    proc = spawn("--child-echo", ep)
    rtts: dict[str, list[float]] = {"raw": [], "cams": []}
    try:
        with Bus(KEYS, BusConfig(mode="router", listen=(ep,))) as bus:
            q: queue.SimpleQueue[bytes] = queue.SimpleQueue()
            sub = bus.session.declare_subscriber(RAW_PONG, lambda s: q.put(s.payload.to_bytes()))
            pub = bus.session.declare_publisher(RAW_PING, **PUBLISH_QOS)
            bus.subscribe(KEYS.state("pong"))
            bus.watch_liveliness(KEYS.alive("pong"))
            while (got := bus.poll(60)) is None or got.kind != "alive":
                pass
            ping = KEYS.state("ping")
            ways = {
                "raw": (lambda: pub.put(payload), lambda: q.get(timeout=10)),
                "cams": (lambda: bus.put(ping, msg), lambda: bus.poll(10)),
            }
            for send, receive in ways.values():
                _warm(send, receive)
            ratios = alternate(ways, "cams", "raw", rounds // block, block, rtts)
            pub.put(b"stop")
            bus.put(KEYS.control("stop"), messages.Control(sender="bench", t=0.0, reason=""))
            sub.undeclare()
            pub.undeclare()
    finally:
        stop_all([proc])
    out: dict[str, float] = {"bytes": len(payload)}
    for kind, values in rtts.items():
        values.sort()
        out[f"{kind}_p50_us"] = 1e6 * values[len(values) // 2] / 2
        out[f"{kind}_p99_us"] = 1e6 * values[int(0.99 * (len(values) - 1))] / 2
    out["ratio_p50"] = statistics.median(ratios)
    return out


def secure_codec(rounds: int, block: int = 25) -> dict[str, float]:
    """CAMS ping-pong over mutual TLS with the ACL vs over plain tcp, alternating blocks."""
    msg = state("ping", 0.0)
    with tempfile.TemporaryDirectory() as tmp:
        sec = issue(Path(tmp), KEYS.prefix.split("/")[1], ["pong", CONTROL_ID])
        plain_ep, tls_ep = free_endpoint(), free_endpoint().replace("tcp/", "tls/")
        procs = [spawn("--child-echo", plain_ep), spawn("--child-echo", tls_ep, str(sec.root))]
        rtts: dict[str, list[float]] = {"plain": [], "mtls": []}
        try:
            hubs = {
                "plain": Bus(KEYS, BusConfig(mode="router", listen=(plain_ep,))),
                "mtls": Bus(
                    KEYS,
                    BusConfig(
                        mode="router", listen=(tls_ep,), security=sec.root, identity=CONTROL_ID
                    ),
                ),
            }
            ping = KEYS.state("ping")
            ways = {}
            for kind, hub in hubs.items():
                hub.subscribe(KEYS.state("pong"))
                hub.watch_liveliness(KEYS.alive("pong"))
                while (got := hub.poll(60)) is None or got.kind != "alive":
                    pass
                ways[kind] = (
                    functools.partial(hub.put, ping, msg),
                    functools.partial(hub.poll, 10),
                )
                _warm(*ways[kind])
            ratios = alternate(ways, "mtls", "plain", rounds // block, block, rtts)
            for hub in hubs.values():
                hub.put(KEYS.control("stop"), messages.Control(sender="bench", t=0.0, reason=""))
            for hub in hubs.values():
                hub.close()
        finally:
            stop_all(procs)
    out: dict[str, float] = {}
    for kind, values in rtts.items():
        values.sort()
        out[f"{kind}_p50_us"] = 1e6 * values[len(values) // 2] / 2
    out["ratio_p50"] = statistics.median(ratios)
    return out


def alternate(ways, a: str, b: str, blocks: int, block: int, rtts) -> list[float]:
    """Round trips of ``a`` and ``b`` in alternating blocks; per block pair, a's median / b's."""
    ratios = []
    for i in range(max(1, blocks)):
        medians = {}
        for kind in (b, a) if i % 2 else (a, b):
            send, receive = ways[kind]
            times = []
            for _ in range(block):
                t = time.perf_counter()
                send()
                receive()
                times.append(time.perf_counter() - t)
            rtts[kind] += times
            medians[kind] = statistics.median(times)
        ratios.append(medians[a] / medians[b])
    return ratios


def _warm(send, receive) -> None:
    """Send until the echo answers (routes settle after a join), then 200 more."""
    got = None
    while got is None:
        send()
        try:
            got = receive()
        except queue.Empty:
            got = None
    for _ in range(200):
        send()
        receive()


def mission(path: Path, *extra: str) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        t = time.monotonic()
        code = subprocess.call(
            [sys.executable, "-m", "cams.cli", "run", str(path), "--speed", "max", "--out", tmp]
            + ["--quiet", *extra],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
        )
        wall = time.monotonic() - t
        summary = json.loads((Path(tmp) / "summary.json").read_text())
        stamps = {
            r.key.rsplit("/", 1)[-1]: r.received
            for r in read_recording(Path(tmp))
            if "/control/" in r.key
        }
    loop = stamps["end"] - stamps["start"]  # the clock running, without process start-up
    return {
        "exit": code,
        "result": summary["result"],
        "sim_time": summary["sim_time"],
        "wall_s": wall,
        "speed": summary["sim_time"] / wall,
        "loop_s": loop,
        "loop_speed": summary["sim_time"] / loop,
    }


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child-publisher":
        child_publisher(sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]))
        return
    if len(sys.argv) > 1 and sys.argv[1] == "--child-echo":
        child_echo(*sys.argv[2:4])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("fanin", "codec", "mission", "secure"))
    ap.add_argument("--pairs", type=int, default=1, help="secure: quickstart pairs (0: none)")
    ap.add_argument("--robots", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2000)
    ap.add_argument("--mission", type=Path, default=ROOT / "missions" / "quickstart.toml")
    args = ap.parse_args()
    if args.only in (None, "fanin"):
        r = fanin(args.robots, 20.0, args.seconds)
        print(
            f"fan-in: {r['robots']} robot processes x (state + activity) at "
            f"{r['rate_hz']:g} Hz for {args.seconds:g} s: {r['received']}/{r['expected']} "
            f"received, lost {r['lost']}; latency p50 {r['p50_ms']:.2f} ms, "
            f"p99 {r['p99_ms']:.2f} ms"
        )
    if args.only in (None, "codec"):
        r = codec(args.rounds)
        print(
            f"codec+bus vs raw zenoh ({r['bytes']:.0f}-byte state, one way = RTT/2, "
            f"{args.rounds} rounds): raw p50 {r['raw_p50_us']:.0f} us p99 "
            f"{r['raw_p99_us']:.0f} us; cams p50 {r['cams_p50_us']:.0f} us p99 "
            f"{r['cams_p99_us']:.0f} us; ratio of medians, per neighbouring blocks, "
            f"median {r['ratio_p50']:.2f} (target <= 1.5)"
        )
    if args.only in (None, "mission"):
        r = mission(args.mission)
        print(
            f"mission {args.mission.name}: {r['result']} (exit {r['exit']}), "
            f"{r['sim_time']:.1f} s simulated; clock loop {r['loop_s']:.1f} s wall = "
            f"{r['loop_speed']:.0f}x real time (target >= 50); whole run with process "
            f"start-up {r['wall_s']:.1f} s = {r['speed']:.0f}x"
        )
    if args.only in (None, "secure"):
        r = secure_codec(args.rounds)
        print(
            f"secure codec+bus (mutual TLS + ACL) vs plain tcp, one way = RTT/2, "
            f"{args.rounds} rounds each: plain p50 {r['plain_p50_us']:.0f} us, mTLS p50 "
            f"{r['mtls_p50_us']:.0f} us; ratio of medians per neighbouring blocks, median "
            f"{r['ratio_p50']:.2f} (target <= 1.3)"
        )
        ratios = []
        for i in range(args.pairs):
            pair = {}
            for kind in ("plain", "secure") if i % 2 == 0 else ("secure", "plain"):
                pair[kind] = mission(args.mission, *(["--secure"] if kind == "secure" else []))
            ratios.append(pair["plain"]["loop_speed"] / pair["secure"]["loop_speed"])
            print(
                f"quickstart clock loop: plain {pair['plain']['loop_speed']:.0f}x, secure "
                f"{pair['secure']['loop_speed']:.0f}x real time ({pair['plain']['result']}, "
                f"{pair['secure']['result']}); slow-down plain/secure {ratios[-1]:.2f}"
            )
        if ratios:
            print(
                f"quickstart slow-down secure vs plain, median {statistics.median(ratios):.2f} "
                "(target <= 1.3)"
            )


if __name__ == "__main__":
    main()
