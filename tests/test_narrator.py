"""Every narration rule, in simulated time (no sleeps)."""

import pytest

from coego_voice.config import ConfigError, NarrationSettings, SentinelConfig
from coego_voice.messages import (
    ArbiterEvent, ArbiterEventKind, BlindEvent, ClearEvent, Description, HazardEvent, Priority,
)
from coego_voice.narrator import Drop, Narrator, RequestDescription, Speak


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def hazard(hid=1, distance=1.0, bearing=0.0, height=0.3, onset=True, stamp=0.0):
    return HazardEvent(stamp, hid, onset, distance, (distance, 0.0, height), bearing, height,
                       0.9, 900, (0, 0))


def make(**settings):
    clock = Clock()
    return Narrator(NarrationSettings(**settings), SentinelConfig(), clock=clock), clock


def kinds(actions):
    return [type(a).__name__ for a in actions]


def spoken(actions):
    return [a.utterance.text for a in actions if isinstance(a, Speak)]


def test_far_hazard_requests_one_description_and_speaks_grounded_sentence():
    n, clock = make()
    assert kinds(n.handle(hazard(distance=1.1))) == ["RequestDescription"]
    assert n.handle(hazard(distance=1.05, onset=False)) == []  # one request in flight at most
    clock.t += 0.4
    (act,) = n.handle(Description(0, 1, "A chair, 3 meters to the right.", "vlm"))
    # the VLM's distance and side are not trusted: geometry says 1 m ahead
    assert act.utterance.text == "Chair, one metre ahead." and not act.interrupt


def test_urgent_cue_at_once_and_from_the_cache():
    n, _ = make()
    acts = n.handle(hazard(distance=0.5, bearing=20, height=1.6))
    assert isinstance(acts[0], Speak) and acts[0].interrupt
    assert acts[0].utterance.cache_key == "urgent:left:head"
    assert acts[0].utterance.priority == Priority.URGENT
    # a hazard that crosses the urgent distance later gets its cue then, once
    n2, _ = make()
    n2.handle(hazard(distance=1.0))
    assert spoken(n2.handle(hazard(distance=0.55, onset=False))) == ["Stop. Obstacle ahead, low."]
    assert spoken(n2.handle(hazard(distance=0.50, onset=False))) == []


def test_description_after_the_hazard_is_gone_or_past_deadline_is_dropped():
    n, clock = make(description_deadline_s=1.0)
    n.handle(hazard(hid=1))
    n.handle(ClearEvent(0, 1, 0.9))
    (act,) = n.handle(Description(0, 1, "box", "vlm"))
    assert isinstance(act, Drop) and "gone" in act.reason
    n.handle(hazard(hid=2))
    clock.t += 1.5
    (act,) = n.handle(Description(0, 2, "box", "vlm"))
    assert isinstance(act, Drop) and "deadline" in act.reason


def test_tick_expires_in_flight_request_so_a_new_one_can_go():
    n, clock = make(description_deadline_s=1.0)
    n.handle(hazard(hid=1))
    clock.t += 2
    assert kinds(n.tick()) == ["Drop"]
    n.handle(ClearEvent(0, 1, 0.9))
    assert kinds(n.handle(hazard(hid=2, bearing=-40))) == ["RequestDescription"]


def test_cooldown_same_hazard_not_repeated_unless_markedly_closer():
    n, clock = make(cooldown_s=8.0, closer_factor=0.6)
    for hid, dist, expect in ((1, 1.1, ["Box, one metre ahead."]), (2, 1.0, []),
                              (3, 0.6, ["Box, half a metre ahead."])):
        n.handle(ClearEvent(0, hid - 1, 0.9))
        clock.t += 1.0
        acts = n.handle(hazard(hid=hid, distance=dist))
        if any(isinstance(a, RequestDescription) for a in acts):
            acts = n.handle(Description(0, hid, "a box", "vlm"))
        assert spoken([a for a in acts if not a.utterance.priority == Priority.URGENT]
                      if acts and isinstance(acts[0], Speak) else acts) == expect
    clock.t += 9.0  # cooldown over
    n.handle(ClearEvent(0, 3, 0.9))
    n.handle(hazard(hid=4, distance=1.1))
    assert spoken(n.handle(Description(0, 4, "a box", "vlm"))) == ["Box, one metre ahead."]


def test_words_per_minute_cap_drops_descriptions_not_urgent_cues():
    n, clock = make(max_words_per_minute=8, cooldown_s=0.0)
    n.handle(hazard(hid=1, bearing=-40))
    assert spoken(n.handle(Description(0, 1, "wooden chair", "vlm")))
    n.handle(ClearEvent(0, 1, 0.9))
    clock.t += 5
    n.handle(hazard(hid=2, bearing=40))
    (act,) = n.handle(Description(0, 2, "tall lamp", "vlm"))
    assert isinstance(act, Drop) and "words" in act.reason
    n.handle(ClearEvent(0, 2, 0.9))
    assert spoken(n.handle(hazard(hid=3, distance=0.4)))  # urgent cue is never capped
    clock.t += 61
    n.handle(ClearEvent(0, 3, 0.9))
    n.handle(hazard(hid=4, bearing=15))
    assert spoken(n.handle(Description(0, 4, "door", "vlm")))


def test_description_never_interrupts_urgent_and_waits_for_it():
    n, clock = make()
    acts = n.handle(hazard(distance=0.5))
    assert kinds(acts) == ["Speak", "RequestDescription"]
    clock.t += 0.3  # urgent cue still playing
    (act,) = n.handle(Description(0, 1, "chair", "vlm"))
    assert isinstance(act, Drop) and "held back" in act.reason
    clock.t += 2.0
    (act,) = n.tick()
    assert isinstance(act, Speak) and not act.interrupt and act.utterance.text.startswith("Chair")


def test_urgent_interrupts_a_description():
    n, clock = make()
    n.handle(hazard(hid=1, distance=1.1))
    (desc,) = n.handle(Description(0, 1, "a table", "vlm"))
    assert not desc.interrupt
    clock.t += 0.2
    (urgent,) = [a for a in n.handle(hazard(hid=1, distance=0.5, onset=False))
                 if isinstance(a, Speak)]
    assert urgent.interrupt and urgent.utterance.priority > desc.utterance.priority


def test_braking_robot_never_says_clear():
    n, clock = make(speak_clear=True)
    n.handle(hazard(hid=1))
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_STARTED, braking=True))
    assert spoken(n.handle(ClearEvent(0, 1, 0.9))) == []
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    n.handle(hazard(hid=2))
    assert spoken(n.handle(ClearEvent(0, 2, 0.9))) == ["Path clear."]
    # a VLM claiming the way is clear while braking is not believed either
    n.handle(ArbiterEvent(0, ArbiterEventKind.STALE_STOP))
    n.handle(hazard(hid=3, bearing=40))
    clock.t += 2.2  # the stop announcement has been said, the answer is still in time
    (act,) = n.handle(Description(0, 3, "The path is clear.", "vlm"))
    assert act.utterance.text.startswith("Obstacle,")


@pytest.mark.parametrize("kind, text", [
    (ArbiterEventKind.ESTOP, "Emergency stop."),
    (ArbiterEventKind.STALE_STOP, "Camera lost, stopping."),
])
def test_arbiter_stops_are_announced_urgently(kind, text):
    n, _ = make()
    (act,) = n.handle(ArbiterEvent(0, kind))
    assert act.utterance.text == text and act.interrupt and n.braking


def test_blind_is_said_once_per_cooldown():
    n, clock = make(blind_cooldown_s=10)
    assert spoken(n.handle(BlindEvent(0, 0.0))) == ["Camera view blocked. Take care."]
    clock.t += 3
    assert spoken(n.handle(BlindEvent(0, 0.0))) == []
    clock.t += 10
    assert spoken(n.handle(BlindEvent(0, 0.0)))


def test_terse_verbosity_only_urgent_and_settings_validated():
    n, _ = make()
    n.update_settings(verbosity="terse")
    assert n.handle(hazard(distance=1.0)) == []
    with pytest.raises(ConfigError, match="verbosity"):
        n.update_settings(verbosity="chatty")
