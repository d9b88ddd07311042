"""A process forked warm is what its cold start would be: session, title, log, exit, signals."""

import multiprocessing.forkserver
import os
import signal
import subprocess
from pathlib import Path

import pytest
from conftest import summary

from cams.net.bus import CONTROL_ID, OPERATOR_ID, Keys, free_endpoint
from cams.net.record import read_recording
from cams.runtime.forkserver import Forked

ROOT = Path(__file__).resolve().parent.parent
QUICKSTART = ROOT / "missions" / "quickstart.toml"


def cmdline(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().strip()


def wait_for_line(log: Path, text: str, proc: Forked) -> None:
    """Until ``text`` is in the log; fails if the process ends first."""
    while text not in (log.read_text() if log.exists() else ""):
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(0.1)  # still running: it has not failed


def test_a_command_runs_with_its_exit_code_and_its_output_in_the_log(tmp_path):
    log = tmp_path / "validate.log"
    ok = Forked(["validate", str(QUICKSTART)], log, dict(os.environ))
    assert ok.wait(120) == 0 and ok.returncode == 0
    assert f"{QUICKSTART}: valid" in log.read_text()
    bad = Forked(["robot", "--mission", str(QUICKSTART), "--id", "nobody"], log, dict(os.environ))
    assert bad.wait(120) == 2
    text = log.read_text()  # appended to: a resumed run keeps the first run's logs
    assert f"{QUICKSTART}: valid" in text
    assert "cams robot:" in text and "nobody" in text and "Traceback" not in text


def test_a_long_running_process_is_its_own_session_titled_and_signalled(tmp_path):
    log = tmp_path / "router.log"
    endpoint = free_endpoint()
    router = Forked(["router", "--listen", endpoint], log, dict(os.environ))
    try:
        wait_for_line(log, "routing on", router)
        assert os.getsid(router.pid) == router.pid  # its own session, as start_new_session
        assert cmdline(router.pid).endswith(f"-m cams.cli router --listen {endpoint}")
        router.send_signal(signal.SIGSTOP)  # a hang fault, then on again
        router.send_signal(signal.SIGCONT)
        with pytest.raises(subprocess.TimeoutExpired):
            router.wait(0.2)
        router.send_signal(signal.SIGKILL)
        assert router.wait(60) == -signal.SIGKILL
    finally:
        if router.poll() is None:
            os.kill(router.pid, signal.SIGKILL)
            router.wait(60)


def test_the_server_runs_one_thread_and_holds_no_socket(tmp_path):
    """What makes forking it safe: no thread to lose, no zenoh session to share."""
    done = Forked(["validate", str(QUICKSTART)], tmp_path / "v.log", dict(os.environ))
    assert done.wait(120) == 0
    server = multiprocessing.forkserver._forkserver._forkserver_pid
    assert server is not None
    assert len(os.listdir(f"/proc/{server}/task")) == 1
    fds = [os.readlink(f"/proc/{server}/fd/{fd}") for fd in os.listdir(f"/proc/{server}/fd")]
    inet = {
        line.split()[9]
        for f in ("tcp", "tcp6", "udp", "udp6")
        for line in Path(f"/proc/{server}/net/{f}").read_text().splitlines()[1:]
    }
    assert not [fd for fd in fds if fd.startswith("socket:[") and fd[8:-1] in inet]


def test_robots_forked_from_one_server_hold_their_own_tokens_and_fail_alone(recorded_run):
    """One warm server forks every process of a run, but each robot joins with its own
    session and liveliness token: `--kill r2@12` takes r2's token away and no other."""
    out, _ = recorded_run
    keys, changes = Keys("short"), {}
    for record in read_recording(out):
        kind, ident = keys.kind_of(record.key)
        if kind == "alive":
            changes.setdefault(ident, []).append(record.alive)
    robots = [r for r in changes if r not in (CONTROL_ID, OPERATOR_ID)]
    assert sorted(robots) == ["r1", "r2"]
    assert changes["r2"] == [True, False]  # appeared, then gone with its process
    assert changes["r1"][0] is True and False not in changes["r1"][:-1]  # up to the end
    alive = {r["id"]: r["alive"] for r in summary(out)["robots"]}
    assert alive == {"r1": True, "r2": False}
