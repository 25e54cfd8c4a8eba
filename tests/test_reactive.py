"""The phone branch: levelling by gravity, the body corridor, zones, coverage, memory."""

import math

import numpy as np
import pytest

from coego_nav.config import NavConfig
from coego_nav.depth import DepthFrame
from coego_nav.geometry import CameraMount
from coego_nav.messages import CoverageEvent
from coego_nav.raycast import render
from coego_nav.reactive import BRAKE, EVADE, INACTIVE, K_PHONE, PhoneBranch, levelling_rotation

CHEST = NavConfig().user.chest_height
G = 9.81


def gravity(pitch_deg: float) -> tuple[float, float, float]:
    """Gravity in the phone's optical frame when it is pitched down by `pitch_deg`."""
    p = math.radians(pitch_deg)
    return (0.0, G * math.cos(p), G * math.sin(p))


def phone_frame(boxes, pitch_deg=0.0, stamp=0.0):
    mount = CameraMount(height=CHEST, pitch=math.radians(pitch_deg))
    return DepthFrame.from_array(render(K_PHONE, mount, boxes, max_range=4.0), K_PHONE, stamp)


def lamp(x: float):
    """A hanging lamp at head height (1.45-1.70 m) whose near face is `x` ahead."""
    return ((x, -0.3, 1.45), (x + 0.3, 0.3, 1.7))


def test_levelling_from_gravity():
    r = levelling_rotation(gravity(0.0))
    assert np.allclose(r @ [0, 0, 1], [1, 0, 0])  # camera axis -> forward
    assert np.allclose(r @ [1, 0, 0], [0, -1, 0])  # image right -> user's right
    r30 = levelling_rotation(gravity(30.0))
    ahead = r30 @ [0, 0, 2.0]  # 2 m along a camera pitched down 30 degrees
    assert ahead[0] == pytest.approx(2 * math.cos(math.radians(30)))
    assert ahead[2] == pytest.approx(-1.0)
    down = levelling_rotation((0.0, 0.0, G))  # looking straight at the floor
    assert np.allclose(down @ [0, -1, 0], [1, 0, 0])  # the phone's top edge is forward


@pytest.mark.parametrize("bad", [(math.nan, G, 0), (0, 0, 0), (1, 2), "down"])
def test_bad_gravity_is_rejected_and_counted(bad):
    branch = PhoneBranch(NavConfig())
    assert branch.process(phone_frame([]), bad) is None
    assert branch.counters["rejected"] == 1 and branch.errors


def test_floor_only_is_inactive_and_a_head_height_lamp_is_not():
    branch = PhoneBranch(NavConfig())
    quiet = branch.process(phone_frame([]), gravity(0), walking_speed=1.0)
    assert quiet.zone == INACTIVE and not quiet.command.active and quiet.hazard is None
    warn = PhoneBranch(NavConfig()).process(phone_frame([lamp(1.2)]), gravity(0), 1.0)
    assert warn.zone == EVADE and warn.command.active and warn.command.twist.vx > 0
    assert warn.hazard.band == "head" and warn.hazard.distance == pytest.approx(1.2, abs=0.05)
    assert warn.hazard.ttc_s == pytest.approx(1.2, abs=0.05)
    stop = PhoneBranch(NavConfig()).process(phone_frame([lamp(0.7)]), gravity(0), 1.0)
    assert stop.zone == BRAKE and stop.command.braking


def test_an_evade_zone_in_time_leaves_what_is_far_at_a_slow_walk_to_the_planner():
    """`evade_within_s`: beyond the stop distance, only what the pair reaches that soon at
    its walking speed. A cabinet's top 1.4 m ahead at 1 m/s is 1.4 s away (evade); at
    0.4 m/s, 3.5 s (the planner's); within the stop distance the brake does not depend on
    it; head height is evaded by distance, as in the paper; 0 is the paper's zones."""
    cabinet = ((1.4, -0.3, 0.0), (1.9, 0.3, 1.2))  # torso height
    cfg = NavConfig()

    def zone(box, speed, within=2.0):
        cfg.reactive.evade_within_s = within
        result = PhoneBranch(cfg).process(phone_frame([box]), gravity(0), speed)
        return result.zone

    assert zone(cabinet, 1.0) == EVADE
    assert zone(cabinet, 0.4) == INACTIVE
    assert zone(cabinet, 0.0) == INACTIVE  # standing still, nothing comes nearer
    assert zone(cabinet, 0.4, within=0.0) == EVADE
    near = ((0.6, -0.3, 0.0), (1.0, 0.3, 1.2))
    assert zone(near, 0.4) == BRAKE and zone(near, 0.0) == BRAKE  # standing: ttc is inf
    assert zone(lamp(1.4), 0.4) == EVADE  # head height: by distance


def test_outside_the_body_corridor_or_too_low_does_not_count():
    beside = ((0.7, 0.8, 0.5), (1.0, 1.1, 1.8))  # a pole beside the path
    ankle = ((0.7, -0.3, 0.0), (1.0, 0.3, 0.15))  # a kerb below the knee
    out = PhoneBranch(NavConfig()).process(phone_frame([beside, ankle]), gravity(20), 1.0)
    assert out.zone == INACTIVE


def test_speckle_is_not_a_hazard():
    depth = render(K_PHONE, CameraMount(height=CHEST), [], max_range=4.0)
    rng = np.random.default_rng(0)
    depth[rng.integers(0, 192, 40), rng.integers(0, 256, 40)] = 0.6
    out = PhoneBranch(NavConfig()).process(DepthFrame.from_array(depth, K_PHONE, 0.0),
                                           gravity(0), 1.0)
    assert out.zone == INACTIVE


def test_evade_turns_toward_the_freer_side():
    wall_left = ((0.9, 0.45, 0.0), (1.6, 0.9, 2.0))
    out = PhoneBranch(NavConfig()).process(phone_frame([lamp(1.2), wall_left]), gravity(0), 1.0)
    assert out.zone == EVADE and out.command.twist.wz < 0 and out.command.twist.vy <= 0


def test_a_step_aside_goes_away_from_the_hazard_even_where_its_side_looks_empty():
    """A branch tip in the right half of the corridor, nothing of it in the strip beside (out
    of the camera's view so close), something farther on the left: step left, not toward it."""
    tip = ((0.6, -0.3, 1.15), (0.68, -0.08, 1.3))
    far_left = ((1.3, 0.5, 0.0), (1.5, 0.9, 2.0))
    branch = PhoneBranch(NavConfig())
    for stamp in (0.0, 0.5, 1.2):  # braking, then stepping aside after brake_hold_s
        out = branch.process(phone_frame([tip, far_left], stamp=stamp), gravity(0), 0.0)
    assert out.zone == BRAKE and "stepping aside" in out.command.reason
    assert out.command.twist.vy > 0 and out.hazard.bearing_deg < 0


def test_bending_down_loses_head_height_coverage_once_then_regains_it():
    branch = PhoneBranch(NavConfig())
    first = branch.process(phone_frame([], 0.0, 0.0), gravity(0.0), 1.0)
    assert not first.coverage_lost and first.events == []
    bent = branch.process(phone_frame([], 35.0, 0.1), gravity(35.0), 1.0)
    again = branch.process(phone_frame([], 35.0, 0.2), gravity(35.0), 1.0)
    assert bent.coverage_lost and [type(e) for e in bent.events] == [CoverageEvent]
    assert again.events == []  # said once
    up = branch.process(phone_frame([], 0.0, 0.3), gravity(0.0), 1.0)
    assert not up.coverage_lost and up.events[0].lost is False


def test_a_hazard_that_rises_out_of_view_is_remembered_until_it_should_be_seen():
    branch = PhoneBranch(NavConfig())
    seen = branch.process(phone_frame([lamp(1.3)], 0.0, 0.0), gravity(0.0), 1.0)
    assert seen.zone == EVADE
    # walking on, the user bends forward: the lamp is above the view, yet still there
    hidden = branch.process(phone_frame([lamp(0.7)], 25.0, 0.6), gravity(25.0), 1.0)
    assert hidden.remembered and hidden.zone == BRAKE
    assert hidden.hazard.point_user[0] == pytest.approx(0.7, abs=0.05)
    # upright again, looking where it was carried to: nothing there, so it is forgotten
    gone = branch.process(phone_frame([], 0.0, 0.7), gravity(0.0), 0.0)
    assert gone.zone == INACTIVE and not gone.remembered


def test_frames_out_of_order_are_rejected():
    branch = PhoneBranch(NavConfig())
    branch.process(phone_frame([], stamp=1.0), gravity(0))
    assert branch.process(phone_frame([], stamp=0.5), gravity(0)) is None
    assert branch.process("frame", gravity(0)) is None
    assert branch.counters["rejected"] == 2
