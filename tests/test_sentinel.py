"""The geometric trigger on synthetic scenes and on the real RealSense frames."""

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from coego_nav.depth import DepthFrame
from coego_nav.geometry import CameraMount, Intrinsics
from coego_voice.config import SentinelConfig
from coego_voice.messages import BlindEvent, ClearEvent, HazardEvent, SightRestoredEvent
from coego_voice.sentinel import Sentinel
from coego_nav.raycast import K_D435, render, to_z16

MOUNT = CameraMount(height=0.4, pitch=math.radians(10))
DATA = Path(__file__).resolve().parents[1] / "coego_voice" / "data" / "realsense_floor"


def frame(depth, stamp=0.0, k=K_D435):
    return DepthFrame.from_array(depth, k, stamp)


def box_at(x, width=0.4, y=0.0, z0=0.0, z1=0.8):
    return ((x, y - width / 2, z0), (x + 0.4, y + width / 2, z1))


def test_bare_floor_never_triggers_but_a_box_does():
    s = Sentinel(SentinelConfig(), MOUNT)
    floor = to_z16(render(K_D435, MOUNT))
    assert s.measure(frame(floor)).distance is None
    no_removal = Sentinel(SentinelConfig(ground_tolerance=0.0, ground_slope_deg=0.0), MOUNT)
    assert no_removal.measure(frame(floor)).near_px > 0  # the floor *is* under 1.2 m
    r = s.measure(frame(to_z16(render(K_D435, MOUNT, [box_at(0.9, y=0.3)]))))
    assert r.distance == pytest.approx(0.9, abs=0.03)
    assert r.bearing_deg > 5 and 0.0 < r.height < 0.8
    assert r.point_base[0] == pytest.approx(0.9, abs=0.03)


def test_float_metres_and_z16_agree():
    depth = render(K_D435, MOUNT, [box_at(1.0)])
    s = Sentinel(SentinelConfig(), MOUNT)
    a, b = s.measure(frame(depth)), s.measure(frame(to_z16(depth)))
    assert a.distance == pytest.approx(b.distance, abs=0.005)


def test_box_beyond_trigger_distance_and_outside_corridor_are_ignored():
    s = Sentinel(SentinelConfig(), MOUNT)
    assert s.measure(frame(render(K_D435, MOUNT, [box_at(1.6)]))).distance is None
    assert s.measure(frame(render(K_D435, MOUNT, [box_at(0.6, y=1.3)]))).distance is None


def test_speckle_pixels_never_trigger():
    depth = render(K_D435, MOUNT)
    rng = np.random.default_rng(1)
    vs, us = rng.integers(0, 480, 400), rng.integers(0, 848, 400)
    depth[vs, us] = 0.5  # 400 isolated near pixels: more than min_cluster_px, no cluster
    assert Sentinel(SentinelConfig(), MOUNT).measure(frame(depth)).distance is None
    s = Sentinel(SentinelConfig(), MOUNT)  # the same, each speck landing on a grid sample
    on_grid = render(K_D435, MOUNT)
    tab = s.tables(frame(on_grid))
    grid_v = np.arange(480)[tab.rows]
    grid_u = np.arange(848)[tab.cols]
    on_grid[rng.choice(grid_v, 400), rng.choice(grid_u, 400)] = 0.5
    r = s.measure(frame(on_grid))
    assert r.near_px > 200 and r.distance is None


@pytest.mark.parametrize("units", [lambda d: d, to_z16], ids=["metres", "z16"])
def test_nearer_speckle_beside_an_object_is_dropped_and_the_object_sized_alone(units):
    """With several clusters, the reading is the robust one's: speckle nearer than a box
    changes neither its distance nor its size."""
    s = Sentinel(SentinelConfig(), MOUNT)
    clean = render(K_D435, MOUNT, [box_at(1.0, y=-0.2)])
    tab = s.tables(frame(clean))
    speckled = clean.copy()
    rng = np.random.default_rng(2)  # 60 lone grid samples at 0.6 m, left of the box
    speckled[rng.choice(np.arange(480)[tab.rows][5:-5:3], 60),
             rng.choice(np.arange(848)[tab.cols][2:40:3], 60)] = 0.6
    alone = s.measure(frame(units(clean)))
    r = s.measure(frame(units(speckled)))
    assert r.near_px > alone.near_px  # the specks are near samples...
    assert r.distance == pytest.approx(alone.distance, abs=1e-6)  # ...but not the reading
    assert r.cluster_px == alone.cluster_px > 0
    nearer = box_at(0.7, width=0.2, y=0.3)
    two = s.measure(frame(units(render(K_D435, MOUNT, [box_at(1.0, y=-0.2), nearer]))))
    assert 0.7 <= two.distance < 0.8 and two.bearing_deg > 0  # the nearer box, on the left
    assert two.cluster_px == s.measure(frame(units(render(K_D435, MOUNT, [nearer])))).cluster_px


def test_thin_pole_is_not_lost_between_grid_samples():
    pole = ((1.0, -0.02, 0.0), (1.04, 0.02, 1.5))  # 4 cm wide, 1 m ahead
    r = Sentinel(SentinelConfig(), MOUNT).measure(frame(render(K_D435, MOUNT, [pole])))
    assert r.distance == pytest.approx(1.0, abs=0.03) and abs(r.bearing_deg) < 3


def test_overhang_above_robot_camera_height_is_reported_with_its_height():
    beam = ((0.8, -0.5, 0.7), (1.0, 0.5, 0.9))  # a bar at 0.7-0.9 m
    mount = CameraMount(height=0.4, pitch=math.radians(-15))  # looking up a little
    r = Sentinel(SentinelConfig(), mount).measure(frame(render(K_D435, mount, [beam])))
    assert r.distance == pytest.approx(0.8, abs=0.05) and r.height > 0.6


def test_debounce_hysteresis_and_release():
    cfg = SentinelConfig(debounce_frames=2, release_frames=2, release_margin=0.2)
    s = Sentinel(cfg, MOUNT)
    near = frame(render(K_D435, MOUNT, [box_at(1.0)]))
    just_beyond = frame(render(K_D435, MOUNT, [box_at(1.3)]))  # inside the release band
    far = frame(render(K_D435, MOUNT, [box_at(2.0)]))
    assert s.process(near)[1] == []  # first frame: debounced
    (ev,) = s.process(near)[1]
    assert isinstance(ev, HazardEvent) and ev.onset and ev.hazard_id == 1
    update = s.process(just_beyond)[1]  # still held by hysteresis
    assert isinstance(update[0], HazardEvent) and not update[0].onset
    assert s.process(far)[1] == []
    (clear,) = s.process(far)[1]
    assert isinstance(clear, ClearEvent) and clear.hazard_id == 1
    assert not s.active


def test_covered_lens_is_blind_not_clear():
    s = Sentinel(SentinelConfig(blind_frames=2), MOUNT)
    covered = frame(np.zeros((480, 848), np.uint16))
    assert s.process(covered)[1] == []
    (ev,) = s.process(covered)[1]
    assert isinstance(ev, BlindEvent) and ev.valid_fraction == 0.0
    ok = frame(to_z16(render(K_D435, MOUNT)))
    s.process(ok)
    assert isinstance(s.process(ok)[1][0], SightRestoredEvent)


def test_nan_and_inf_float_depth_are_no_reading():
    depth = render(K_D435, MOUNT, [box_at(0.9)])
    depth[:, ::2] = np.nan
    depth[::3] = np.inf
    r = Sentinel(SentinelConfig(), MOUNT).measure(frame(depth))
    assert r.distance == pytest.approx(0.9, abs=0.05)


# Real frames, camera about 0.1 m above the floor, roughly level. Looked at by eye: every
# frame but 000005 (door and shelves beyond 1.2 m) and 000006 (rocking chair beyond 1.2 m)
# has an obstacle within 1.2 m in the walking corridor.
REAL_TRIGGERS = {"000000", "000001", "000002", "000003", "000004", "000007", "000008", "000009"}


def test_real_frames_trigger_on_obstacles_not_on_bare_floor():
    k = Intrinsics.from_json(DATA / "cam_params_realsense.json")
    mount = CameraMount(height=0.1)
    triggered = set()
    for path in sorted((DATA / "depth").glob("*.png")):
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        r = Sentinel(SentinelConfig(), mount).measure(DepthFrame.from_array(depth, k, 0.0))
        if r.distance is not None:
            triggered.add(path.stem)
            assert 0.3 < r.distance < 1.2
    assert triggered == REAL_TRIGGERS
    # without floor removal, the bare floor of 000005 and 000006 triggers
    bare = Sentinel(SentinelConfig(ground_tolerance=0.0, ground_slope_deg=0.0), mount)
    depth = cv2.imread(str(DATA / "depth" / "000006.png"), cv2.IMREAD_UNCHANGED)
    assert bare.measure(DepthFrame.from_array(depth, k, 0.0)).distance is not None


@pytest.mark.parametrize("covered", ["speckle", "near_everywhere"])
def test_a_covered_lens_is_a_blocked_camera_the_robot_stands_and_it_is_said(covered):
    """Depth nearer than the sensor's minimum range is "too near or blocked", not a clear
    view: a hand over a D435 reads near-zero depth with speckle (5-50 mm, dropouts), a cloth
    20-160 mm everywhere. The robot stands, and "Camera view blocked." is said once, then
    again once its cooldown has passed while it lasts."""
    from coego_nav.config import NavConfig
    from coego_nav.depth import DepthFrame
    from coego_nav.geometry import CameraMount
    from coego_nav.raycast import K_D435
    from coego_nav.robot_branch import RobotBranch
    from coego_voice.guide import Guide

    rng = np.random.default_rng(7)
    shape = (K_D435.height, K_D435.width)
    if covered == "speckle":
        depth = rng.integers(5, 51, shape).astype(np.uint16)
        depth[rng.random(shape) < 0.3] = 0  # dropouts
    else:
        depth = rng.integers(20, 161, shape).astype(np.uint16)
    branch = RobotBranch(NavConfig(), CameraMount(height=0.4))
    step = branch.process(DepthFrame.from_array(depth, K_D435, 0.0), (3.0, 0.0))
    assert step.command.active and step.command.twist.is_zero
    assert step.command.reason == "camera view blocked"
    clock = [0.0]
    guide = Guide.for_tests(clock=lambda: clock[0])
    cooldown = guide.voice.narrator.settings.blind_cooldown_s
    said = []
    for k in range(int((cooldown + 3.0) * 15)):
        clock[0] = k / 15
        guide.robot_frame(DepthFrame.from_array(depth, K_D435, clock[0]))
        guide.tick(clock[0])
        guide.voice.poll()
    said = [r["text"] for r in guide.records if r["event"] == "speak"]
    assert said.count("Camera view blocked. Take care.") == 2, said
