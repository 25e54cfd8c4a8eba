"""A kinematic 2-D world for the navigation tests: boxes as obstacles, the robot's pose
integrated from its commands, obstacle points handed to the costmap in F_R (all around, as
if the robot saw 360 degrees). The depth-rendering simulator is a separate, fuller harness."""

from __future__ import annotations

import math

import numpy as np

from coego_nav.config import NavConfig
from coego_nav.geometry import CameraMount
from coego_nav.robot_branch import RobotBranch


def box_points(lo, hi, spacing=0.025) -> np.ndarray:
    """Points on the outline of an axis-aligned box (x0, y0) - (x1, y1), world frame."""
    (x0, y0), (x1, y1) = lo, hi
    nx = max(2, int((x1 - x0) / spacing) + 1)
    ny = max(2, int((y1 - y0) / spacing) + 1)
    xs, ys = np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)
    return np.concatenate([np.stack([xs, np.full(nx, y0)], 1), np.stack([xs, np.full(nx, y1)], 1),
                           np.stack([np.full(ny, x0), ys], 1), np.stack([np.full(ny, x1), ys], 1)])


def clearance(pose, boxes) -> float:
    """Distance from the robot's centre to the nearest box (0 inside one)."""
    x, y = pose[0], pose[1]
    best = math.inf
    for (x0, y0), (x1, y1) in boxes:
        dx = max(x0 - x, 0.0, x - x1)
        dy = max(y0 - y, 0.0, y - y1)
        best = min(best, math.hypot(dx, dy))
    return best


def drive(boxes, goal, cfg: NavConfig | None = None, start=(0.0, 0.0, 0.0), dt=0.05,
          max_time=60.0, pair_side: float | None = None):
    """Run the robot branch's costmap, APF and command logic until the goal is reached or
    time runs out (`pair_side`: plan for the pair, the user that far across the robot's
    track). Returns (reached, time, min clearance, trace of poses, planner)."""
    branch = RobotBranch(cfg or NavConfig(), CameraMount(height=0.4))
    grid, planner = branch.costmap, branch.planner
    world = np.concatenate([box_points(*b) for b in boxes]) if boxes else np.zeros((0, 2))
    x, y, yaw = start
    trace, min_clear = [], math.inf
    t = 0.0
    while t < max_time:
        c, s = math.cos(yaw), math.sin(yaw)
        rel = world - (x, y)
        local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1],
                          np.full(len(rel), 0.3)], 1)
        grid.update(local, t, dt)
        gx, gy = goal[0] - x, goal[1] - y
        plan = planner.plan(grid, (c * gx + s * gy, -s * gx + c * gy), t, pair_side)
        if plan.mode == "arrived":
            return True, t, min_clear, np.array(trace), planner
        cmd = branch.decide(plan, t, dt).twist
        x += (c * cmd.vx - s * cmd.vy) * dt
        y += (s * cmd.vx + c * cmd.vy) * dt
        yaw += cmd.wz * dt
        t += dt
        trace.append((x, y, yaw, plan.mode))
        min_clear = min(min_clear, clearance((x, y), boxes))
    return False, t, min_clear, trace, planner
