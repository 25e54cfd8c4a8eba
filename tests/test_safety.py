"""The collision guard on the arbiter's output: clearance as a distance, and the phone's
sidestep mirrored when the robot sees its side blocked."""

import numpy as np

from coego_nav.config import CostmapConfig
from coego_nav.costmap import INSCRIBED, Costmap
from coego_nav.messages import Twist
from coego_nav.safety import CommandGuard, guard


def wall_at(y: float) -> Costmap:
    """A wall along x at lateral offset `y` (F_R), seen by the costmap."""
    grid = Costmap(CostmapConfig())
    xs = np.arange(-0.8, 2.5, 0.025)
    grid.update(np.stack([xs, np.full_like(xs, y), np.full_like(xs, 0.3)], 1))
    return grid


def test_inside_the_inscribed_zone_the_guard_lets_it_out_never_further_in():
    grid = wall_at(0.30)  # the centre is 0.30 m from the wall: inside the 0.35 m zone
    assert grid.cost_at(0.0, 0.0) >= INSCRIBED and grid.cost_at(0.0, 0.15) >= INSCRIBED
    # every cell between here and the wall costs the same, so only a distance can tell
    # "further in" from "along": the step toward the wall is cut, the rest passes
    toward = guard(grid, Twist(0.0, 0.25, 0.0))
    assert toward.vy == 0.0 and toward.vx == 0.0
    assert guard(grid, Twist(0.0, -0.25, 0.0)) == Twist(0.0, -0.25, 0.0)
    along = guard(grid, Twist(0.3, 0.0, 0.0))
    assert along.vx > 0.0  # parallel to the wall: no nearer
    turn_only = guard(grid, Twist(0.0, 0.25, 0.5))
    assert turn_only.wz == 0.5  # rotation never cut


def test_clear_ground_and_a_standing_command_pass_untouched():
    grid = wall_at(1.5)
    cmd = Twist(0.6, 0.1, 0.2)
    assert guard(grid, cmd) == cmd
    assert guard(grid, Twist(0.0, 0.0, 0.3)) == Twist(0.0, 0.0, 0.3)
    assert guard(Costmap(CostmapConfig()), cmd) == cmd  # nothing on the map at all


def test_a_blocked_phone_sidestep_goes_the_other_way_and_keeps_that_side():
    left_wall = wall_at(0.45)
    step_left = Twist(0.0, 0.25, 0.15)
    assert guard(left_wall, step_left).vy < 0.25  # cut on its own side ...
    guarded = CommandGuard()
    assert guarded(left_wall, step_left, "phone") == Twist(0.0, -0.25, -0.15)  # ... mirrored
    # a step later the left is still asked for and would now pass, part way: stay right,
    # rather than dither between two half-open sides
    open_left = wall_at(0.62)
    assert guard(open_left, step_left).vy > 0.0
    assert guarded(open_left, step_left, "phone").vy < 0.0
    # the phone asks for the right itself: nothing to mirror, the memory ends
    assert guarded(open_left, Twist(0.0, -0.25, -0.15), "phone") == Twist(0.0, -0.25, -0.15)
    assert guarded(open_left, step_left, "phone").vy > 0.0
    # a person's teleop is never mirrored: only cut
    assert CommandGuard()(left_wall, step_left, "teleop").vy >= 0.0


def test_both_sides_blocked_leaves_only_the_turn():
    grid = wall_at(0.45)
    xs = np.arange(-0.8, 2.5, 0.025)
    grid.update(np.concatenate([
        np.stack([xs, np.full_like(xs, 0.45), np.full_like(xs, 0.3)], 1),
        np.stack([xs, np.full_like(xs, -0.45), np.full_like(xs, 0.3)], 1)]))
    out = CommandGuard()(grid, Twist(0.0, 0.25, 0.15), "phone")
    assert abs(out.vy) < 0.25 and out.wz != 0.0
