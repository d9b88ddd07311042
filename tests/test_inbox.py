"""The team inbox awaits teammates' messages by number, not by arrival (cams.runtime.inbox)."""

from cams.net.bus import Inbound
from cams.net.messages import Activity, Clock, Progress

KEY = "cams/m/robot/r2/activity"


def activity(n, t=0.1):
    msg = Activity(robot="r2", t=t, task=None, behavior=None, progress=0.0, motivation={}, n=n)
    return Inbound(KEY, "activity", "r2", msg, 0.0)


def progress(n, t=0.15):
    msg = Progress(task="job", t=t, robot="r2", progress=0.5, done=False, n=n)
    return Inbound("cams/m/robot/r2/progress/job", "progress", "r2", msg, 0.0)


def test_a_forgery_without_a_number_or_with_one_come_stands_in_for_nothing():
    from cams.runtime.inbox import TeamInbox

    inbox, refused = TeamInbox("r1"), []

    def refuse(key, why):
        refused.append(why)

    clock = Clock(tick=3, t=0.3, dt=0.1, sent={"r1": 7, "r2": 2})
    assert inbox.missing(clock) == ["r2"]
    first = activity(1)
    assert inbox.hold(first, refuse) and inbox.missing(clock) == ["r2"]
    assert inbox.hold(progress(0), refuse)  # unnumbered, as a forger on r2's key sends it
    assert refused == ["a team message from 'r2' without its number"]
    again = activity(1, t=0.2)  # number 1 again: taken in (its content is checked), not counted
    assert inbox.hold(again, refuse) and inbox.missing(clock) == ["r2"]
    assert inbox.hold(activity(3), refuse) and inbox.missing(clock) == ["r2"]  # 2 is not here
    assert inbox.hold(activity(3, t=0.25), refuse)  # 3 twice, above what has come in a row
    assert refused[1:] == ["a team message from 'r2' numbered 3 twice"]
    second = progress(2)
    assert inbox.hold(second, refuse) and inbox.missing(clock) == []
    due = inbox.due(clock)  # in (time, sender, key, arrival) order; later activities wait
    assert due[0] is first and due[-1] is second and again not in due
    assert not inbox.hold(Inbound(KEY, "clock", None, clock, 0.0), refuse)  # not a team message


def test_a_welcomed_teammate_is_awaited_only_for_what_it_sends_from_then():
    from cams.runtime.inbox import TeamInbox

    inbox, refused = TeamInbox("r1"), []
    back = Clock(tick=9, t=0.9, dt=0.1, sent={"r2": 5})
    assert inbox.missing(back) == ["r2"]  # 1..5 never came: it was cut off
    inbox.welcome(back, ["r2"])
    assert inbox.missing(back) == []
    late = activity(4, t=0.5)
    assert inbox.hold(late, lambda key, why: refused.append(why)) and refused == []
    assert inbox.due(back) == [late]  # taken in, but awaited by nobody
    assert inbox.missing(Clock(tick=10, t=1.0, dt=0.1, sent={"r2": 6})) == ["r2"]
    inbox.hold(activity(6, t=0.9), lambda key, why: refused.append(why))
    assert inbox.missing(Clock(tick=10, t=1.0, dt=0.1, sent={"r2": 6})) == []
