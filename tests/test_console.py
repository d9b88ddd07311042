"""The operator's console (issue 31) in a real browser: Chromium driven by Playwright, on a
real mission of 16 robots over real zenoh (``cams run --console``), one mission for
every check; and the console's parts by hand (the board, the command checks, the key)."""

import json
import math
import os
import shutil
import signal
import subprocess
import threading
import time

import pytest
from conftest import CAMS, ROOT, our_processes, summary

from cams.config.mission import load_mission
from cams.net.bus import Bus, BusConfig, Keys
from cams.net.messages import Event, RobotView, State, TaskView, View

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SHOTS = ROOT / "runs" / "test_console"  # the screenshot, for a person to look at
ROBOTS = [f"r{i:02d}" for i in range(1, 17)]
HANG = 120.0  # s: a hang guard for every wait, not a speed target
CELL = 0.5  # m: the mission's [terrain] resolution, one map cell


def mission_text(speed: float = 2.0) -> str:
    lines = [
        f"""
[mission]
id = "console"
seed = 4
time_limit = 3000.0
speed = {speed}
tick = 0.1
end = "open"  # it runs until the last test ends it (End mission), whatever is done

[terrain]
generator = "mars"
size = [96, 96]
resolution = 0.5

[terrain.mars]
relief = 0.4
craters = 2
crater_radius = [2.0, 4.0]
boulders = 4
boulder_radius = [0.2, 0.3]
boulder_height = 0.2

[[prohibited]]
id = "blast"
kind = "blast zone"
shape = "polygon"
points = [[30.0, 30.0], [38.0, 30.0], [38.0, 36.0], [30.0, 38.0]]

[[chargers]]
id = "dock"
at = [2.0, 20.0]
slots = 2

[alliance]
theta = 5.0
delta_slow = 0.2
delta_fast = 2.0
phi = 60.0
psi = 20.0
lambda = 200.0
rho = 2.0
tau = 3.0
"""
    ]
    for i, rid in enumerate(ROBOTS):
        model = "atrv-mini-e" if i < 2 else "atrv-mini"
        x, y = 3.0 + 3.0 * (i % 4), 3.0 + 3.0 * (i // 4)
        lines.append(
            f'[[robots]]\nid = "{rid}"\nmodel = "{model}"\nstart = [{x}, {y}, 0.0]\n'
            'behaviors = ["path_planner"]\n'
        )
    for j in range(32):  # far goals round the edge of the site: every robot drives a while
        a = 2 * math.pi * j / 32
        x, y = 24.0 + 20.0 * math.cos(a), 24.0 + 20.0 * math.sin(a)
        lines.append(
            f'[[tasks]]\nid = "goal{j:02d}"\nbehavior = "path_planner"\n'
            f"goal = [{x:.1f}, {y:.1f}, 0.0]\n"
        )
    return "\n".join(lines)


class Watch:
    """The test's own session: every robot's states and events, and the operator's commands."""

    def __init__(self, endpoint: str):
        self.bus = Bus(Keys("console"), BusConfig(mode="client", connect=(endpoint,)))
        k = self.bus.keys
        for key in (k.state(), k.event(), k.control()):
            self.bus.subscribe(key)
        self.states: dict[tuple[str, float], State] = {}
        self.newest: dict[str, State] = {}
        self.events: list[Event] = []
        self.commands: list[tuple[str, object]] = []
        self.lock = threading.RLock()
        self.going = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while self.going:
            got = self.bus.poll(0.2)
            if got is None:
                continue
            with self.lock:
                if got.kind == "state":
                    self.states[(got.ident, got.message.t)] = got.message
                    self.newest[got.ident] = got.message
                elif got.kind == "event":
                    self.events.append(got.message)
                elif got.kind == "control":
                    self.commands.append((got.ident, got.message))

    def until(self, done, what: str) -> None:
        deadline = time.monotonic() + HANG
        while True:
            with self.lock:
                if done():
                    return
            assert time.monotonic() < deadline, f"not within {HANG:g} s: {what}"
            time.sleep(0.05)

    def event(self, robot: str, kind: str, after: float = -1.0):
        with self.lock:
            return next(
                (e for e in self.events if e.robot == robot and e.event == kind and e.t > after),
                None,
            )

    def after(self, robot: str, t: float) -> list[State]:
        with self.lock:
            return sorted(
                (s for (r, st), s in self.states.items() if r == robot and st > t + 1e-9),
                key=lambda s: s.t,
            )

    def close(self) -> None:
        self.going = False
        self.thread.join()
        self.bus.close()


@pytest.fixture(scope="module")
def mission_run(tmp_path_factory):
    """``cams run --console 127.0.0.1:0`` of the 16-robot mission: (URL with token, Watch, run).

    Every process it started is stopped at the end, even when a test fails.
    """
    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    pytest.importorskip("playwright.sync_api", reason="playwright not installed (the test extra)")
    root = tmp_path_factory.mktemp("console")
    path = root / "console.toml"
    path.write_text(mission_text())
    proc = subprocess.Popen(
        [*CAMS, "run", str(path), "--out", str(root / "run"), "--quiet", "--console", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=ROOT,
    )
    watch = None
    printed: list[str] = []
    try:
        endpoint = url = None
        for line in proc.stdout:
            printed.append(line)
            if "recording to" in line:
                endpoint = line.split(" on ")[-1].split(";")[0]
            if line.startswith("cams run: console on "):
                url = line.removeprefix("cams run: console on ").strip()
                break
        assert endpoint and url and "#token=" in url, "".join(printed)
        threading.Thread(
            target=lambda: [printed.append(x) for x in proc.stdout], daemon=True
        ).start()
        watch = Watch(endpoint)
        yield url, watch, proc
    finally:
        if watch is not None:
            watch.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
        for pid in our_processes(str(path)):
            os.kill(pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (apt-get install chromium)")
    pytest.importorskip("playwright.sync_api", reason="playwright not installed (the test extra)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def page(browser, mission_run):
    url, *_ = mission_run
    page = browser.new_page(viewport={"width": 1500, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_selector("#robots g.robot[visibility=visible]", timeout=HANG * 1000)
    yield page
    page.close()
    assert errors == []


DRAWN = """() => {
  const svg = document.getElementById("map"), inv = svg.getScreenCTM().inverse(), out = {};
  for (const g of document.querySelectorAll("#robots g.robot[visibility=visible]")) {
    const p = new DOMPoint(0, 0).matrixTransform(g.getScreenCTM()).matrixTransform(inv);
    out[g.id.slice(6)] = [p.x, -p.y, +g.dataset.t, g.dataset.state];
  }
  return out;
}"""


def reply(page) -> str:
    page.wait_for_function(
        "() => !document.getElementById('reply').classList.contains('wait')"
        " && document.getElementById('reply').textContent",
        timeout=HANG * 1000,
    )
    return page.inner_text("#reply")


# ---------------------------------------------------------------- in the browser
@pytest.mark.slow
def test_every_robot_is_drawn_within_a_cell_of_its_state_and_a_screenshot_is_saved(
    mission_run, page
):
    """Where each of the 16 arrows is drawn (from the SVG's own transforms, in world
    metres) is within one map cell of the pose its robot's state had at the drawn time,
    as the test's own subscriber got it; then the page is saved as a PNG."""
    _, watch, _ = mission_run
    watch.until(
        lambda: len(watch.newest) == 16 and sum(s.v > 0.1 for s in watch.newest.values()) >= 8,
        "every robot on the bus, half of them under way",
    )
    page.wait_for_function(
        "() => document.querySelectorAll('#robots g.robot[data-state=working]').length >= 8",
        timeout=HANG * 1000,
    )
    drawn = page.evaluate(DRAWN)
    assert sorted(drawn) == ROBOTS
    watch.until(
        lambda: all((r, t) in watch.states for r, (_, _, t, _) in drawn.items()), "the states drawn"
    )
    for rid, (x, y, t, _) in drawn.items():
        pose = watch.states[(rid, t)].pose
        assert math.hypot(x - pose[0], y - pose[1]) <= CELL, (rid, (x, y), pose)
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "console-16-robots.png"))
    assert (SHOTS / "console-16-robots.png").stat().st_size > 10_000
    rows = page.locator("#robots-table tbody tr")
    assert rows.count() == 16
    assert page.locator("#tasks-table tbody tr").count() == 32


@pytest.mark.slow
def test_a_command_without_the_token_is_refused(mission_run, page, browser):
    """A page opened without the token: its Stop is refused and nothing goes on the bus
    (the keyed release sent after it is the first command for r01 the bus carries); a
    WebSocket from another origin is turned away; a wrong token is refused."""
    url, watch, _ = mission_run
    bare = browser.new_page()
    try:
        bare.goto(url.split("#")[0])
        bare.wait_for_selector("#row-r01 button[data-verb=stop]")
        bare.click("#row-r01 button[data-verb=stop]")
        assert reply(bare).startswith("stop r01: refused: a command needs the console's token")
    finally:
        bare.close()
    page.click("#row-r01 button[data-verb=release]")
    assert reply(page) == "release r01: sent"
    watch.until(
        lambda: any(c == "release" and m.robot == "r01" for c, m in watch.commands),
        "the keyed release on the bus",
    )
    sent = [c for c, m in watch.commands if m.robot == "r01"]
    assert sent[0] == "release" and "stop" not in sent

    import urllib.error
    import urllib.request

    base = url.split("#")[0]
    with urllib.request.urlopen(base) as got:  # the page, with its policy
        assert "default-src 'self'" in got.headers["Content-Security-Policy"]
        assert got.headers["X-Frame-Options"] == "DENY"
    for name in ("security.json", "..%2Fsecurity%2Foperator%2Fpassword", "console.toml"):
        with pytest.raises(urllib.error.HTTPError) as missing:
            urllib.request.urlopen(base + name)
        assert missing.value.code == 404  # only the page's own three files are served
    with pytest.raises(urllib.error.HTTPError) as rebound:  # a name pointed at 127.0.0.1
        urllib.request.urlopen(urllib.request.Request(base, headers={"Host": "evil.example"}))
    assert rebound.value.code == 403
    with pytest.raises(urllib.error.HTTPError) as posted:  # no HTTP request commands
        urllib.request.urlopen(urllib.request.Request(base + "ws", data=b"verb=stop"))
    assert posted.value.code in (400, 405)

    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    ws_url = url.split("#")[0].replace("http://", "ws://") + "ws"
    with pytest.raises(InvalidStatus) as refused:
        connect(ws_url, origin="http://elsewhere.example").close()
    assert refused.value.response.status_code == 403
    with connect(ws_url) as ws:  # no browser, no origin: it may watch, but not command
        first = json.loads(ws.recv())
        assert first["type"] == "site" and first["mission"] == "console"
        ws.send(json.dumps({"type": "command", "id": 1, "verb": "stop", "token": "guess"}))
        while (got := json.loads(ws.recv()))["type"] != "reply":
            pass
        assert got["ok"] is False and "token" in got["reason"]


@pytest.mark.slow
def test_the_cancel_button_stops_the_holder(mission_run, page):
    """Cancel on a task under way: accepted; its holder stands from its next tick with no
    task, nobody takes the task up, and its row reaches ``canceled``."""
    _, watch, _ = mission_run
    page.wait_for_selector("#tasks-table tr[data-state=underway]", timeout=HANG * 1000)
    row = page.locator("#tasks-table tr[data-state=underway]").first
    task = row.get_attribute("id").removeprefix("task-")
    row.locator("button[data-verb=cancel]").click()
    assert reply(page) == f"cancel {task}: accepted"
    watch.until(
        lambda: any(
            e.event == "canceled" and e.task == task and e.detail["holding"] for e in watch.events
        ),
        "the holder hears the cancel",
    )
    canceled = next(
        e for e in watch.events if e.event == "canceled" and e.task == task and e.detail["holding"]
    )
    holder = canceled.robot
    watch.until(lambda: watch.after(holder, canceled.t), "a tick after the cancel")
    first = watch.after(holder, canceled.t)[0]
    assert first.t == pytest.approx(canceled.t + 0.1) and first.v == 0.0 and first.task is None
    page.wait_for_selector(f"#task-{task}[data-state=canceled]", timeout=HANG * 1000)
    with watch.lock:
        assert not any(s.task == task for r in ROBOTS for s in watch.after(r, canceled.t))


@pytest.mark.slow
def test_a_task_dispatched_from_the_form_completes(mission_run, page):
    """The form's path_planner template, its goal moved near the start and its priority
    raised: accepted, and its row (a task the mission file never had) reaches completed."""
    page.click("#dispatch summary")
    page.select_option("#behavior", "path_planner")
    text = page.input_value("#tasks-text")
    assert 'behavior = "path_planner"' in text and "goal = [" in text
    lines = [
        "goal = [10.0, 16.0, 0.0]" if line.startswith("goal =") else line
        for line in text.splitlines()
    ]
    page.fill(
        "#tasks-text",
        "\n".join(lines).replace('id = "path_planner-1"', 'id = "extra"') + "\npriority = 5\n",
    )
    page.click("#send-tasks")
    assert reply(page) == "add: accepted"
    page.wait_for_selector("#task-extra[data-state=completed]", timeout=HANG * 1000)


@pytest.mark.slow
def test_a_zone_drawn_on_the_map_is_closed_and_opened(mission_run, page):
    """Close a zone…: four corners clicked on the map become control/close's polygon
    (within a cell of where they were clicked, in world metres), accepted and drawn; its
    Open button opens it again."""
    _, watch, _ = mission_run
    corners = [(14.0, 18.0), (18.0, 18.0), (18.0, 22.0), (14.0, 22.0)]  # off every goal
    page.on("dialog", lambda d: d.accept("pit"))
    page.click("#draw")
    for x, y in corners:
        box = page.evaluate(
            """([x, y]) => { const m = document.getElementById("map").getScreenCTM();
                 const p = new DOMPoint(x, -y).matrixTransform(m); return [p.x, p.y]; }""",
            [x, y],
        )
        page.mouse.click(*box)
    page.click("#draw-done")
    assert reply(page) == "close pit: accepted"
    watch.until(
        lambda: any(c == "tasks" and m.reason == "close" for c, m in watch.commands),
        "control tells the robots",
    )
    told = next(m for c, m in watch.commands if c == "tasks" and m.reason == "close")
    assert told.zone == "pit" and len(told.polygon) == 4
    for (x, y), (tx, ty) in zip(corners, told.polygon, strict=True):
        assert math.hypot(x - tx, y - ty) <= CELL
    page.wait_for_selector("#closed polygon", state="attached", timeout=HANG * 1000)
    page.click("#closed-list button[data-verb=open]")
    assert reply(page) == "open pit: accepted"
    page.wait_for_selector("#closed polygon", state="detached", timeout=HANG * 1000)


@pytest.mark.slow
def test_a_robot_taken_out_of_service_and_back(mission_run, page):
    """Out on r16: accepted, and it shows ``out`` once it holds no task; In: back."""
    page.click("#row-r16 button[data-verb=decommission]")
    assert reply(page) == "decommission r16: accepted"
    page.wait_for_selector("#robot-r16[data-state=out]", state="attached", timeout=HANG * 1000)
    page.click("#row-r16 button[data-verb=recommission]")
    assert reply(page) == "recommission r16: accepted"
    page.wait_for_function(
        "() => document.getElementById('robot-r16').dataset.state !== 'out'", timeout=HANG * 1000
    )


@pytest.mark.slow
def test_stop_all_turns_every_robot_stopped_and_release_all_lets_them_go(mission_run, page):
    """Stop all: every robot's arrow and row say ``stopped`` and, on the bus, every robot
    stands from its stop on; Release all: none is stopped, and they drive again."""
    _, watch, _ = mission_run
    t0 = max(s.t for s in watch.newest.values())
    page.click("#stop-all")
    assert reply(page) == "stop all: sent"
    page.wait_for_function(
        "() => document.querySelectorAll('#robots g.robot[data-state=stopped]').length == 16",
        timeout=HANG * 1000,
    )
    assert page.locator("#robots-table .chip", has_text="stopped").count() == 16
    watch.until(lambda: all(watch.event(r, "stopped", t0) for r in ROBOTS), "every stop event")
    stops = {r: watch.event(r, "stopped", t0).t for r in ROBOTS}
    watch.until(lambda: all(len(watch.after(r, stops[r])) >= 5 for r in ROBOTS), "ticks stopped")
    with watch.lock:
        for r in ROBOTS:
            assert all(s.v == 0.0 for s in watch.after(r, stops[r])[:5]), r
    page.click("#release-all")
    assert reply(page) == "release all: sent"
    page.wait_for_function(
        "() => document.querySelectorAll('#robots g.robot[data-state=stopped]').length == 0",
        timeout=HANG * 1000,
    )


# ---------------------------------------------------------------- by hand
def test_the_board_colours_robots_and_times_waits(tmp_path):
    from cams.console.board import Board

    path = tmp_path / "m.toml"
    path.write_text(mission_text())
    board = Board(load_mission(path), clock=iter(range(100)).__next__)
    board.alive("r01", True)
    robots = {
        "r01": RobotView("goal00", 0.5, 3.0, None, [1.0, 2.0, 0.0]),
        "r02": RobotView(None, 0.0, 3.0, 0.0, [4.0, 2.0, 0.0]),
        "r03": RobotView("goal01", 0.0, 3.0, 0.5, [5.0, 2.0, 0.0], stopped=True),
    }
    tasks = {"goal00": TaskView(0.2, "r01", False, state="underway")}
    board.view(View(t=3.0, robots=robots, tasks=tasks))
    board.alive("r04", False)
    states = {r["id"]: r["state"] for r in board.frame()["robots"]}
    assert (states["r01"], states["r02"], states["r03"]) == ("working", "depleted", "stopped")
    assert states["r04"] == "lost" and states["r05"] == "joining"
    board.view(View(t=7.0, robots={}, tasks={"goal01": TaskView(0.0, None, False, state="ready")}))
    board.view(View(t=9.5, robots={}, tasks={"goal01": TaskView(0.1, "r03", False, "underway")}))
    task = next(t for t in board.frame()["tasks"] if t["id"] == "goal01")
    assert task["waiting"] == 9.5  # ready from the start until taken up at 9.5 s


def test_the_console_checks_a_command_as_the_cli_does(tmp_path):
    from cams.console.orders import Refused, check

    path = tmp_path / "m.toml"
    path.write_text(mission_text())
    mission = load_mission(path)
    assert check({"verb": "stop", "robot": None}, mission) == {
        "verb": "stop",
        "reason": "",
        "robot": None,
    }
    assert check({"verb": "priority", "task": "goal03", "priority": 2}, mission)["priority"] == 2
    square = [[1, 1], [3, 1], [3, 3]]
    assert check({"verb": "close", "zone": "z", "polygon": square}, mission)["polygon"] == [
        [1.0, 1.0],
        [3.0, 1.0],
        [3.0, 3.0],
    ]
    assert check({"verb": "decommission", "robot": "r02"}, mission)["mode"] is None
    for bad, said in (
        ({"verb": "launch"}, "verb: expected one of pause, resume, stop, release, cancel"),
        ({"verb": "stop", "robot": "r99"}, "robot: expected one of r01, "),
        ({"verb": "cancel"}, "task: expected a text of 1 to 64 characters, found None"),
        ({"verb": "priority", "task": "goal03", "priority": "high"}, "priority: expected a whole"),
        ({"verb": "add", "tasks": ""}, "tasks: expected a text of 1 to 1000000 characters"),
        ({"verb": "close", "zone": "z", "polygon": [[1, 1], [2, 2]]}, "polygon: expected 3 to"),
        ({"verb": "close", "zone": "z", "polygon": [[1, 1], [2, 2], [1, "x"]]}, "polygon: "),
        ({"verb": "decommission", "robot": None}, "robot: expected one of r01"),
        ({"verb": "decommission", "robot": "r01", "mode": "now"}, "mode: expected reassign or"),
    ):
        with pytest.raises(Refused, match=said):
            check(bad, mission)


@pytest.mark.slow
def test_end_mission_ends_the_open_mission(mission_run, page):
    """End mission (control/finish): accepted; the page says the mission ended, and
    ``cams run`` ends with it, succeeded."""
    *_, run = mission_run
    page.click("#finish")
    assert reply(page) == "finish: accepted"
    page.wait_for_selector("#status.ended", timeout=HANG * 1000)
    assert run.wait(HANG) == 0


@pytest.mark.slow
def test_a_recording_on_the_time_slider(recorded_run, browser):
    """``cams replay RUN --console``: the page without commands; at the slider's end the
    clock is the run's last time and each robot is drawn within a cell of the summary's
    final pose (r2, killed midway, where it died); a command over the socket is refused."""
    out, _ = recorded_run
    proc = subprocess.Popen(
        [*CAMS, "replay", str(out), "--console", "0"], stdout=subprocess.PIPE, text=True
    )
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    try:
        line = proc.stdout.readline()
        assert line.startswith("cams replay: console on http://127.0.0.1:"), line
        url = line.split(" on ")[1].strip()
        page.goto(url)
        page.wait_for_selector("#timeline:not([hidden])")
        assert not page.is_visible("#stop-all") and not page.is_visible("#robots-table button")
        last = page.eval_on_selector("#slider", "s => +s.max")
        assert last > 10
        page.eval_on_selector(
            "#slider", f"s => {{ s.value = {last}; s.dispatchEvent(new Event('input')); }}"
        )
        end = summary(out)
        page.wait_for_function(
            "() => document.getElementById('at').textContent === "
            "document.getElementById('clock').textContent.split(' = ')[1]",
            timeout=HANG * 1000,
        )  # the last frame drawn
        shown = float(page.inner_text("#clock").split(" = ")[1].split(" s")[0])
        assert end["sim_time"] - 0.05 <= shown <= end["sim_time"] + 1.0
        drawn = page.evaluate(DRAWN)
        for r in end["robots"]:
            x, y, _, _ = drawn[r["id"]]
            fx, fy, _ = r["final_pose"]
            assert math.hypot(x - fx, y - fy) <= CELL, (r["id"], (x, y), r["final_pose"])

        from websockets.sync.client import connect

        with connect(url.replace("http://", "ws://") + "ws") as ws:
            ws.send(json.dumps({"type": "command", "id": 1, "verb": "stop", "token": "x"}))
            while (got := json.loads(ws.recv()))["type"] != "reply":
                pass
            assert got["ok"] is False and "refused" in got["reason"]
    finally:
        page.close()
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_the_key_is_a_fresh_token_or_the_operators_password(tmp_path, capsys):
    from cams.cli import EXIT_INVALID, main
    from cams.cli.console import key_of
    from cams.net.credentials import issue

    one, shown = key_of(None, "console")
    assert len(one) >= 32 and shown == f"#token={one}" and key_of(None, "console")[0] != one
    sec = issue(tmp_path / "sec", "console", ["r01", "control", "operator"], auth="usrpwd")
    password, said = key_of(sec.root, "console")
    assert password == sec.password_of("operator") and password not in said
    assert said.endswith("operator/password)")
    path = tmp_path / "m.toml"
    path.write_text(mission_text())
    assert main(["console", "--mission", str(path)]) == EXIT_INVALID
    assert "no zenoh endpoint: give --connect EP" in capsys.readouterr().err
    join = ["--connect", "tcp/127.0.0.1:9"]
    assert main(["console", "--mission", str(path), *join, "--secure", str(tmp_path)]) == 2
    assert "security.json: not found" in capsys.readouterr().err
    assert main(["console", "--mission", str(tmp_path / "none.toml"), *join]) == EXIT_INVALID
    with pytest.raises(SystemExit) as bad:
        main(["console", "--mission", str(path), "--listen", "host:port"])
    assert bad.value.code == EXIT_INVALID
