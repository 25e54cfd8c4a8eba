"""Every narration rule, in simulated time (no sleeps)."""

import pytest

from coego_nav.messages import CoverageEvent, FormationEvent
from coego_voice.config import ConfigError, NarrationSettings, SentinelConfig
from coego_voice.messages import (
    ArbiterEvent, ArbiterEventKind, BlindEvent, ClearEvent, Description, HazardEvent,
    MotionEvent, PhoneHazardEvent, Priority,
)
from coego_voice.narrator import Drop, Narrator, RequestDescription, Speak

HEAD, LEGS = 1.6, 0.3


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def hazard(hid=1, distance=1.0, bearing=0.0, height=LEGS, onset=True, stamp=0.0):
    return HazardEvent(stamp, hid, onset, distance, (distance, 0.0, height), bearing, height,
                       0.9, 900, (0, 0))


def make(**settings):
    clock = Clock()
    return Narrator(NarrationSettings(**settings), SentinelConfig(), clock=clock), clock


def kinds(actions):
    return [type(a).__name__ for a in actions]


def spoken(actions):
    return [a.utterance.text for a in actions if isinstance(a, Speak) and not a.utterance.earcon]


def earcons(actions):
    return [a.utterance.earcon for a in actions if isinstance(a, Speak) and a.utterance.earcon]


def override(braking=True, side="ahead", band="head", kind=ArbiterEventKind.OVERRIDE_STARTED):
    return ArbiterEvent(0, kind, braking, "phone", side, band)


def test_far_hazard_requests_one_description_and_speaks_grounded_sentence():
    n, clock = make()
    assert kinds(n.handle(hazard(distance=1.1))) == ["RequestDescription"]
    assert n.handle(hazard(distance=1.05, onset=False)) == []  # one request in flight at most
    clock.t += 0.4
    (act,) = n.handle(Description(0, 1, "A chair, 3 meters to the right.", "vlm"))
    # the VLM's distance and side are not trusted: geometry says 1 m ahead
    assert act.utterance.text == "Chair, one metre ahead."
    assert act.utterance.priority == Priority.DESCRIPTION and act.utterance.about == "robot:1"


def test_urgent_cue_only_for_body_height_and_from_the_cache():
    n, _ = make()
    acts = n.handle(hazard(distance=0.5, bearing=20, height=HEAD))
    assert isinstance(acts[0], Speak) and acts[0].utterance.cache_key == "urgent:left:head"
    assert acts[0].utterance.priority == Priority.URGENT and acts[0].utterance.is_safety
    assert acts[0].utterance.text == "Head-height obstacle on your left."
    # at leg height the robot sees it and the handle tells: no words (but at `detailed`)
    n2, _ = make()
    n2.handle(hazard(distance=1.0))
    (drop,) = [a for a in n2.handle(hazard(distance=0.55, onset=False)) if isinstance(a, Drop)]
    assert "leg height" in drop.reason
    n3, _ = make(verbosity="detailed")
    n3.handle(hazard(distance=1.0))
    assert spoken(n3.handle(hazard(distance=0.55, onset=False))) == ["Low obstacle ahead."]
    assert spoken(n3.handle(hazard(distance=0.50, onset=False))) == []  # once per hazard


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


def test_a_queued_warning_no_longer_true_is_reported_so_before_it_plays():
    n, clock = make()
    n.handle(hazard(hid=1, distance=1.1))
    (act,) = n.handle(Description(0, 1, "a box", "vlm"))
    assert n.still_holds(act.utterance) is None
    n.handle(ClearEvent(0, 1, 0.9))
    assert "gone" in n.still_holds(act.utterance)
    assert n.handle(CoverageEvent(0, True, 40.0)) == []
    clock.t += 1.0
    (cov,) = n.tick()
    assert n.still_holds(cov.utterance) is None
    n.handle(CoverageEvent(0, False, 0.0))
    assert n.still_holds(cov.utterance)
    (fm,) = n.handle(FormationEvent(0, True, "narrow"))
    n.handle(FormationEvent(0, False, "wide"))
    assert n.still_holds(fm.utterance)


def test_tick_expires_in_flight_request_so_a_new_one_can_go():
    n, clock = make(description_deadline_s=1.0)
    n.handle(hazard(hid=1))
    clock.t += 2
    assert kinds(n.tick()) == ["Drop"]
    n.handle(ClearEvent(0, 1, 0.9))
    assert kinds(n.handle(hazard(hid=2, bearing=-40))) == ["RequestDescription"]


def test_the_same_thing_is_not_said_again_within_the_cooldown_unless_markedly_closer():
    n, clock = make(cooldown_s=60.0, closer_factor=0.6)
    for hid, dist, expect in ((1, 1.1, ["Box, one metre ahead."]), (2, 1.0, []),
                              (3, 0.6, ["Box, half a metre ahead."])):
        n.handle(ClearEvent(0, hid - 1, 0.9))
        clock.t += 1.0
        acts = n.handle(hazard(hid=hid, distance=dist))
        if any(isinstance(a, RequestDescription) for a in acts):
            acts = n.handle(Description(0, hid, "a box", "vlm"))
        assert spoken(acts) == expect
    clock.t += 61.0  # cooldown over
    n.handle(ClearEvent(0, 3, 0.9))
    n.handle(hazard(hid=4, distance=1.1))
    assert spoken(n.handle(Description(0, 4, "a box", "vlm"))) == ["Box, one metre ahead."]


def test_a_nameless_obstacle_at_leg_height_is_not_described_but_at_detailed():
    n, _ = make()
    n.handle(hazard(hid=1))
    (act,) = n.handle(Description(0, 1, "Obstacle, one metre ahead.", "geometric"))
    assert isinstance(act, Drop) and "nothing to name" in act.reason
    n.handle(hazard(hid=2, height=HEAD, distance=1.0, bearing=40))
    assert spoken(n.handle(Description(0, 2, "Obstacle.", "geometric"))) == [
        "Obstacle, one metre to your left, at head height."]
    d, _ = make(verbosity="detailed")
    d.handle(hazard(hid=1))
    assert spoken(d.handle(Description(0, 1, "Obstacle.", "geometric")))


def test_words_per_minute_cap_drops_descriptions_not_safety_cues():
    n, clock = make(max_words_per_minute=8, cooldown_s=0.0)
    n.handle(hazard(hid=1, bearing=-40))
    assert spoken(n.handle(Description(0, 1, "wooden chair", "vlm")))
    n.handle(ClearEvent(0, 1, 0.9))
    clock.t += 5
    n.handle(hazard(hid=2, bearing=40))
    (act,) = n.handle(Description(0, 2, "tall lamp", "vlm"))
    assert isinstance(act, Drop) and "words" in act.reason
    n.handle(ClearEvent(0, 2, 0.9))
    assert spoken(n.handle(hazard(hid=3, distance=0.4, height=HEAD)))  # never capped
    clock.t += 61
    n.handle(ClearEvent(0, 3, 0.9))
    n.handle(hazard(hid=4, bearing=15))
    assert spoken(n.handle(Description(0, 4, "door", "vlm")))


def test_motion_gets_earcons_and_body_height_hazards_words_the_first_time():
    n, clock = make()
    acts = n.handle(override(True, "ahead", "legs"))
    assert earcons(acts) == ["brake"] and spoken(acts) == []  # felt through the handle
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    clock.t += 3
    acts = n.handle(override(False, "left", "head"))
    assert earcons(acts) == ["evade_right"]  # away from the hazard, panned to that side
    assert spoken(acts) == ["Head-height obstacle on your left."]  # where; the earcon: what
    assert [a.utterance.priority for a in acts if not a.utterance.earcon] == [Priority.URGENT]
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    clock.t += 2  # no odometry here: within 3 s it is the same hazard
    acts = n.handle(override(False, "left", "head"))  # the same hazard again: an earcon only
    assert earcons(acts) == ["evade_right"] and spoken(acts) == []
    clock.t += 0.3
    acts = n.handle(override(True, "left", "head", ArbiterEventKind.ZONE_CHANGED))
    assert earcons(acts) == ["zone"] and spoken(acts) == []


def test_quiet_says_body_height_hazards_and_faults_only():
    n, _ = make(verbosity="quiet")
    assert n.handle(hazard(distance=1.0)) == []  # no description
    assert spoken(n.handle(hazard(hid=2, distance=0.5, height=HEAD)))
    assert spoken(n.handle(ArbiterEvent(0, ArbiterEventKind.STALE_STOP)))
    assert spoken(n.handle(BlindEvent(0, 0.0)))
    n.handle(CoverageEvent(0, True, 40.0))
    n.clock.t += 1.0
    assert spoken(n.tick()) == ["Phone facing down."]


def test_coverage_lost_for_a_moment_is_not_said_and_a_longer_loss_once():
    n, clock = make()
    n.handle(CoverageEvent(0, True, 40.0))
    clock.t += 0.6
    assert spoken(n.tick()) == []
    assert kinds(n.handle(CoverageEvent(0, False, 0.0))) == ["Drop"]  # back before it was said
    clock.t += 0.6
    assert spoken(n.tick()) == []
    n.handle(CoverageEvent(0, True, 40.0))
    clock.t += 1.0
    (cue,) = n.tick()
    assert cue.utterance.priority == Priority.SAFETY
    n.handle(CoverageEvent(0, True, 40.0))
    clock.t += 2.0
    assert n.tick() == []


def test_a_waist_height_override_the_robots_camera_sees_too_is_an_earcon_only():
    n, clock = make()
    n.handle(hazard(hid=1, distance=1.0, height=0.5))  # the robot's camera: a cabinet
    acts = n.handle(override(True, "ahead", "torso"))
    assert earcons(acts) == ["brake"] and spoken(acts) == []
    n.handle(ClearEvent(0, 1, 0.9))
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    clock.t += 3
    assert spoken(n.handle(override(True, "left", "torso"))) == [  # a branch, unseen by it
        "Waist-height obstacle on your left."]


def test_two_cues_about_one_hazard_never_name_different_actions_within_two_seconds():
    n, clock = make(verbosity="detailed")
    assert spoken(n.handle(override(False, "right", "legs"))) == [
        "Stepping around: obstacle at leg height, on your right."]
    clock.t += 0.1
    acts = n.handle(override(True, "right", "legs"))  # one override changing zone: a tick
    assert spoken(acts) == [] and earcons(acts) == ["zone"]
    assert any("contradict" in a.reason for a in acts if isinstance(a, Drop))
    clock.t += 2.5
    assert spoken(n.handle(override(True, "right", "legs")))


def test_resume_waits_until_the_robot_walks_at_its_speed_again():
    n, clock = make()
    n.handle(override(True, "ahead", "legs"))
    assert n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED)) == []
    clock.t += 0.2
    assert n.handle(MotionEvent(0, 0.05, 0.8)) == []  # still nearly standing
    assert n.handle(MotionEvent(0, 0.5, 0.8)) == []
    assert earcons(n.handle(MotionEvent(0, 0.7, 0.8))) == ["resume"]
    assert n.handle(MotionEvent(0, 0.8, 0.8)) == []  # once
    # a new override before the robot walks on: no resume at all
    n.handle(override(True, "ahead", "legs"))
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    clock.t += 1.0
    n.handle(override(True, "ahead", "legs"))
    assert earcons(n.handle(MotionEvent(0, 0.8, 0.8))) == []


def test_braking_robot_never_says_clear():
    n, clock = make(speak_clear=True, description_deadline_s=3.0)  # the 2.2 s below in time
    n.handle(hazard(hid=1))
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_STARTED, braking=True))
    assert spoken(n.handle(ClearEvent(0, 1, 0.9))) == []
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    n.handle(hazard(hid=2))
    assert spoken(n.handle(ClearEvent(0, 2, 0.9))) == ["Path clear."]
    # a VLM claiming the way is clear while braking is not believed either
    n.handle(ArbiterEvent(0, ArbiterEventKind.STALE_STOP))
    n.handle(hazard(hid=3, bearing=40, height=HEAD))
    clock.t += 2.2
    (act,) = n.handle(Description(0, 3, "The path is clear.", "vlm"))
    assert act.utterance.text.startswith("Obstacle,")


@pytest.mark.parametrize("kind, text, priority", [
    (ArbiterEventKind.ESTOP, "Emergency stop.", Priority.URGENT),
    (ArbiterEventKind.STALE_STOP, "Camera lost, stopping.", Priority.SAFETY),
    (ArbiterEventKind.ROBOT_LOST, "Stop. The robot is not responding.", Priority.URGENT),
])
def test_stops_and_faults_are_safety_cues(kind, text, priority):
    n, _ = make()
    (act,) = n.handle(ArbiterEvent(0, kind))
    assert act.utterance.text == text and act.utterance.priority == priority and n.braking


def test_blind_is_said_once_per_cooldown():
    n, clock = make(blind_cooldown_s=10)
    assert spoken(n.handle(BlindEvent(0, 0.0))) == ["Camera view blocked. Take care."]
    clock.t += 3
    assert spoken(n.handle(BlindEvent(0, 0.0))) == []
    clock.t += 10
    assert spoken(n.handle(BlindEvent(0, 0.0)))


def test_verbosity_changes_at_run_time_and_settings_are_validated():
    n, _ = make()
    n.update_settings(verbosity="quiet")
    assert n.handle(hazard(distance=1.0)) == []
    n.update_settings(verbosity="detailed")
    assert kinds(n.handle(hazard(hid=2, distance=1.0))) == ["RequestDescription"]
    with pytest.raises(ConfigError, match="verbosity"):
        n.update_settings(verbosity="chatty")
    with pytest.raises(ConfigError, match="resume_fraction"):
        n.update_settings(resume_fraction=float("nan"))


def test_a_body_height_hazard_the_phone_sees_is_said_once_with_or_without_an_override():
    n, clock = make()
    (act,) = n.handle(PhoneHazardEvent(0, "left", "head", 1.4, (1.3, 0.4, 1.7)))
    assert act.utterance.text == "Head-height obstacle on your left."
    assert act.utterance.is_safety and act.utterance.meta["point_user"] == (1.3, 0.4, 1.7)
    clock.t += 0.5  # the phone then brakes for it: the earcon, no second sentence
    acts = n.handle(override(True, "left", "head"))
    assert earcons(acts) == ["brake"] and spoken(acts) == []
    assert n.handle(PhoneHazardEvent(0, "left", "legs", 1.0, (1.0, 0.4, 0.3))) == []
    # walked past it: one on the same side at the same height is a new one
    for _ in range(40):
        clock.t += 0.1
        n.handle(MotionEvent(clock.t, 0.8, 0.8))
    assert spoken(n.handle(PhoneHazardEvent(0, "left", "head", 1.4, (1.3, 0.4, 1.7))))


def test_one_hazard_whose_side_flips_as_the_pair_nears_it_is_said_once():
    n, clock = make()
    assert spoken(n.handle(PhoneHazardEvent(0, "ahead", "head", 1.5, (1.5, 0.0, 1.7))))
    clock.t += 0.2
    assert spoken(n.handle(PhoneHazardEvent(0, "right", "head", 1.3, (1.3, -0.2, 1.7)))) == []
    assert spoken(n.handle(PhoneHazardEvent(0, "right", "torso", 1.3, (1.3, -0.2, 1.2))))


def test_without_odometry_a_hazard_at_the_same_height_is_new_after_a_few_seconds():
    n, clock = make()
    assert spoken(n.handle(PhoneHazardEvent(0, "left", "head", 1.4, (1.3, 0.4, 1.7))))
    clock.t += 30  # a voice node has no odometry: a lamp 30 s later is another lamp
    assert spoken(n.handle(PhoneHazardEvent(0, "right", "head", 1.4, (1.3, -0.4, 1.7))))


def test_bad_motion_and_unknown_bands_are_dropped_not_raised():
    n, clock = make()
    n.handle(override(True, "ahead", "legs"))
    n.handle(ArbiterEvent(0, ArbiterEventKind.OVERRIDE_ENDED))
    for speed, commanded in ((float("nan"), 1.0), (0.0, float("nan")), (float("inf"), 1.0)):
        assert kinds(n.handle(MotionEvent(clock.t, speed, commanded))) == ["Drop"]
    clock.t += 3
    acts = n.handle(override(True, "left", "feet"))  # a band from the wire we do not know
    assert earcons(acts) == ["brake"]
    assert spoken(n.handle(PhoneHazardEvent(0, "left", "torso", 1.0, (1.0, 0.3, 1.1))))


def test_the_robot_lost_warning_is_said_again_after_the_robot_came_back():
    n, clock = make()
    assert spoken(n.handle(ArbiterEvent(0, ArbiterEventKind.ROBOT_LOST)))
    assert spoken(n.handle(ArbiterEvent(0, ArbiterEventKind.ROBOT_LOST))) == []
    n.handle(ArbiterEvent(0, ArbiterEventKind.ROBOT_BACK))
    clock.t += 100
    assert spoken(n.handle(ArbiterEvent(0, ArbiterEventKind.ROBOT_LOST)))


def test_a_queued_action_cue_the_robot_no_longer_does_is_not_said():
    n, clock = make(verbosity="detailed")
    (stop,) = [a for a in n.handle(override(True, "left", "head")) if not a.utterance.earcon]
    assert n.still_holds(stop.utterance) is None
    n.handle(override(False, "left", "head", ArbiterEventKind.ZONE_CHANGED))  # now evading
    assert "something else" in n.still_holds(stop.utterance)


def test_a_phone_lost_soon_after_a_bend_is_said_and_a_loss_in_cooldown_waits_for_it():
    """"Phone facing down." and "Phone camera lost." are two cues with a cooldown each: a
    phone that dies 3 s after the user bent down is said; the same loss again within its
    cooldown is said once the cooldown ends, if it still holds."""
    n, clock = make()
    n.handle(CoverageEvent(0, True, 70.0))  # the user bends down
    clock.t += 1.0
    assert spoken(n.tick()) == ["Phone facing down."]
    clock.t += 2.0
    n.handle(CoverageEvent(0, True, 0.0, "silent"))  # and the phone dies, still lost
    clock.t += 1.0
    assert spoken(n.tick()) == ["Phone camera lost."]
    n.handle(CoverageEvent(0, False, 0.0, "silent"))  # back ...
    clock.t += 1.0
    n.handle(CoverageEvent(0, True, 0.0, "silent"))  # ... and lost again, within its cooldown
    clock.t += 1.0
    assert spoken(n.tick()) == []
    clock.t += n.settings.blind_cooldown_s
    assert spoken(n.tick()) == ["Phone camera lost."]  # still lost when the cooldown ended
