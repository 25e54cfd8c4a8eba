"""The last check before the robot moves: the arbiter's output against the robot's own
costmap, like Nav2's collision monitor on the command stream.

An override from the phone knows what is in front of the *user*, not what is beside the
robot; a turn toward "the freer side" must not walk the robot into a wall it can see. The
guard rolls the command forward over a short horizon and scales the translation down (never
the rotation, which does not move the robot's centre) until the robot's centre stays out of
the inscribed zone, or no deeper into it than it already is.

Example:
    >>> from coego_nav.config import CostmapConfig
    >>> from coego_nav.costmap import Costmap
    >>> grid = Costmap(CostmapConfig()); grid.update(np.array([[0.6, 0.0, 0.3]]))
    >>> guard(grid, Twist(0.8, 0.0, 0.0)).vx < 0.8
    True
"""

from __future__ import annotations

import numpy as np

from coego_nav.costmap import INSCRIBED, Costmap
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


def guard(grid: Costmap, twist: Twist, horizon: float = 0.8, steps: int = 6) -> Twist:
    """`twist` with its translation scaled down as far as needed to stay clear."""
    if twist.vx == 0.0 and twist.vy == 0.0:
        return twist
    here = grid.cost_at(0.0, 0.0)
    for scale in SCALES[:-1]:
        cand = Twist(twist.vx * scale, twist.vy * scale, twist.wz)
        pts = rollout(cand, horizon, steps)
        i, j = grid.to_cell(pts[:, 0], pts[:, 1])
        ok = grid.inside(i, j)
        costs = grid.cost[i[ok], j[ok]]
        if here < INSCRIBED and (costs < INSCRIBED).all():
            return cand
        if here >= INSCRIBED and (costs <= here).all():
            return cand  # already inside: may get out, not further in
    return Twist(0.0, 0.0, twist.wz)
