"""The one grammar of --fault ROBOT@SECONDS:KIND[:ARG] (and --kill ROBOT@SECONDS)."""

import pytest

from cams.runtime.faults import KINDS, Fault, grammar, parse_fault, parse_kill


def test_kill_and_its_shorthand_are_the_same_fault():
    assert parse_fault("scout1@40:kill") == parse_kill("scout1@40") == Fault("scout1", 40.0, "kill")
    assert parse_fault("hauler-b@0.5:kill") == Fault("hauler-b", 0.5)


def test_the_robot_id_may_hold_an_at_sign_only_before_the_last_one():
    assert parse_fault("a@b@3:kill").robot == "a@b"


@pytest.mark.parametrize(
    "text, words",
    [
        ("scout1", "ROBOT@SECONDS:KIND"),
        ("@4:kill", "ROBOT@SECONDS:KIND"),
        ("scout1@:kill", "ROBOT@SECONDS:KIND"),
        ("scout1@-1:kill", "ROBOT@SECONDS:KIND"),
        ("scout1@nan:kill", "ROBOT@SECONDS:KIND"),
        ("scout1@inf:kill", "ROBOT@SECONDS:KIND"),
        ("scout1@4", "ROBOT@SECONDS:KIND"),
        ("scout1@4:explode", "unknown kind 'explode'"),
        ("scout1@4:kill:3", "kill takes no argument"),
    ],
)
def test_malformed_faults_say_what_was_expected(text, words):
    with pytest.raises(ValueError, match=words) as err:
        parse_fault(text)
    assert repr(text) in str(err.value)


def test_kinds_with_an_argument_check_its_range():
    for kind in (k for k in KINDS.values() if k.arg is not None):
        low, high = kind.arg_range
        inside = high if high < float("inf") else low + 1.0
        assert parse_fault(f"r@1:{kind.name}:{inside:g}").arg == inside
        for bad in (f"{low:g}", "nan", "inf" if high < float("inf") else "-1", "", "x"):
            with pytest.raises(ValueError, match=kind.arg):
                parse_fault(f"r@1:{kind.name}:{bad}")


def test_a_duration_may_be_inf_as_its_range_says():
    for kind in ("hang", "freeze", "mute", "partition"):  # (0, inf]: for the rest of the run
        assert parse_fault(f"scout1@40:{kind}:inf") == Fault("scout1", 40.0, kind, float("inf"))


def test_the_grammar_lists_every_kind():
    assert all(f":{name}" in grammar() for name in KINDS)


@pytest.mark.parametrize("text", ["scout1", "scout1@", "@3", "scout1@-2", "scout1@x"])
def test_malformed_kill_shorthand(text):
    with pytest.raises(ValueError, match="--kill expects ROBOT@SECONDS"):
        parse_kill(text)


def test_the_new_kinds_take_a_duration():
    for kind in ("hang", "freeze", "mute", "partition"):
        assert parse_fault(f"r2@1.5:{kind}:3") == Fault("r2", 1.5, kind, 3.0)
        with pytest.raises(ValueError, match="DURATION"):
            parse_fault(f"r2@1:{kind}")


@pytest.mark.parametrize("text", ["0", "-1", "nan", "inf", "x", ""])
def test_lockstep_seconds_must_be_positive_and_finite(text):
    import argparse

    from cams.cli.common import seconds

    with pytest.raises(argparse.ArgumentTypeError, match="expected seconds > 0"):
        seconds(text)
