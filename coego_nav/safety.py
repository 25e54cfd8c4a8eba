"""The last check before the robot moves: the arbiter's output against the robot's own
costmap, like Nav2's collision monitor on the command stream.

An override from the phone knows what is in front of the *user*, not what is beside the
robot; a turn toward "the freer side" must not walk the robot into a wall it can see. The
guard rolls the command forward over a short horizon and scales the translation down (never
the rotation, which does not move the robot's centre) until the robot's centre keeps the
inscribed radius from every obstacle cell, or, already nearer, gets no nearer. Clearance is
a distance, not a cost: inside the inscribed zone every cell costs the same, and a cost test
would let the robot slide on into the wall.

With `mirror=True` (the phone's sidestep), a sidestep the guard cuts is tried on the other
side too: the phone picked its side from the user's view, the robot knows what is beside it.
`CommandGuard` keeps a side once it has mirrored, so the pair does not dither between two
half-blocked sides.

Example:
    >>> from coego_nav.config import CostmapConfig
    >>> from coego_nav.costmap import Costmap
    >>> grid = Costmap(CostmapConfig()); grid.update(np.array([[0.6, 0.0, 0.3]]))
    >>> guard(grid, Twist(0.8, 0.0, 0.0)).vx < 0.8
    True
    >>> grid = Costmap(CostmapConfig()); grid.update(np.array([[0.0, 0.45, 0.3]]))  # a wall left
    >>> guard(grid, Twist(0.0, 0.25, 0.15), mirror=True)           # the step goes right
    Twist(vx=0.0, vy=-0.25, wz=-0.15)
"""

from __future__ import annotations

import numpy as np

from coego_nav.costmap import Costmap
from coego_nav.messages import Twist

SCALES = (1.0, 0.5, 0.25, 0.0)


def rollout(twist: Twist, horizon: float, steps: int) -> np.ndarray:
    """(steps, 2) F_R positions of the robot's centre under a constant `twist`."""
    t = np.linspace(horizon / steps, horizon, steps)
    if abs(twist.wz) < 1e-6:
        return np.stack([twist.vx * t, twist.vy * t], 1)
    yaw = twist.wz * t  # exact arcs for a constant body twist
    s, c = np.sin(yaw), np.cos(yaw)
    x = (twist.vx * s - twist.vy * (1 - c)) / twist.wz
    y = (twist.vx * (1 - c) + twist.vy * s) / twist.wz
    return np.stack([x, y], 1)


def mirrored(twist: Twist) -> Twist:
    """The same sidestep and turn to the other side."""
    return Twist(twist.vx, -twist.vy, -twist.wz)


def clearance(obstacles_xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from each of `points` (M, 2) to the nearest obstacle cell centre (N, 2)."""
    d = points[:, None, :] - obstacles_xy[None, :, :]
    return np.sqrt(np.min(np.einsum("mnk,mnk->mn", d, d), axis=1))


def _scaled(obstacles: np.ndarray, twist: Twist, need: float, horizon: float,
            steps: int) -> Twist:
    for scale in SCALES[:-1]:
        cand = Twist(twist.vx * scale, twist.vy * scale, twist.wz)
        if clearance(obstacles, rollout(cand, horizon, steps)).min() >= need:
            return cand
    return Twist(0.0, 0.0, twist.wz)


def guard(grid: Costmap, twist: Twist, horizon: float = 0.8, steps: int = 6,
          mirror: bool = False) -> Twist:
    """`twist` with its translation scaled down as far as needed to stay clear."""
    if twist.vx == 0.0 and twist.vy == 0.0:
        return twist
    obstacles = grid.obstacle_points()
    if len(obstacles) == 0:
        return twist
    here = float(clearance(obstacles, np.zeros((1, 2)))[0])
    # already inside: no nearer, give or take half a cell (distances are to cell centres);
    # over the whole horizon, so at most a creep of res / 2 per 0.8 s gets through
    need = min(grid.cfg.inscribed_radius, here - grid.cfg.resolution / 2)
    safe = _scaled(obstacles, twist, need, horizon, steps)
    if mirror and twist.vy != 0.0 and safe != twist:
        other = _scaled(obstacles, mirrored(twist), need, horizon, steps)
        if abs(other.vy) > abs(safe.vy):
            return other
    return safe


class CommandGuard:
    """`guard` for the arbiter's output, with the phone's sidestep mirrored when the robot
    sees its side blocked, and kept mirrored while the phone asks for the same side."""

    def __init__(self):
        self._flipped_side = 0.0  # the sign of the phone's vy that is being mirrored

    def __call__(self, grid: Costmap, twist: Twist, source: str) -> Twist:
        if source != "phone" or twist.vy == 0.0:
            self._flipped_side = 0.0
            return guard(grid, twist)
        side = float(np.sign(twist.vy))
        if self._flipped_side == side:  # already on the other side: stay there
            safe = guard(grid, mirrored(twist))
            if safe.vy != 0.0:
                return safe
            self._flipped_side = 0.0  # that side closed too: judge both afresh
        safe = guard(grid, twist, mirror=True)
        self._flipped_side = side if np.sign(safe.vy) == -side else 0.0
        return safe
