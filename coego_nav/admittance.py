"""Admittance control: the APF force drives a virtual mass-damper, `M dv/dt + D v = F`, whose
velocity becomes a (vx, vy, wz) command for a robot that faces where it walks.

The semi-implicit step `v' = (M v + F dt) / (M + D dt)` is stable for any dt; its steady
state is `v = F / D`, so `D` sets how force maps to speed and `M / D` the time constant.
Heading control turns toward the wished direction and walks forward at `|v| cos(error)`; a
share (`lateral_gain`) of the sideways wish is sent as vy (a quadruped can sidestep).

Example:
    >>> ctl = Admittance(AdmittanceConfig())
    >>> for _ in range(250): out = ctl.step((1.6, 0.0), 0.02)  # 5 s, ten time constants
    >>> round(out.vx, 2), out.wz
    (0.8, 0.0)
"""

from __future__ import annotations

import math

from coego_nav.config import AdmittanceConfig, MotionLimits
from coego_nav.messages import Twist


def toward(current: float, target: float, max_step: float) -> float:
    """One axis: slowing down (toward zero, or across it) is immediate; speeding up moves at
    most `max_step` per call. A reversal passes through zero first."""
    if target * current < 0:
        current = 0.0
    if abs(target) <= abs(current):
        return target
    return current + max(-max_step, min(max_step, target - current))


def limit(target: Twist, current: Twist, limits: MotionLimits, dt: float,
          scale: float = 1.0) -> Twist:
    """Clamp `target` to the velocity limits (times `scale`), then accel-limit from `current`."""
    vx = max(limits.vx_min * scale, min(limits.vx_max * scale, target.vx))
    vy = max(-limits.vy_max * scale, min(limits.vy_max * scale, target.vy))
    wz = max(-limits.wz_max * scale, min(limits.wz_max * scale, target.wz))
    return Twist(toward(current.vx, vx, limits.ax_max * dt),
                 toward(current.vy, vy, limits.ay_max * dt),
                 toward(current.wz, wz, limits.aw_max * dt))


class Admittance:
    """Force in, velocity command out; keeps the virtual velocity between steps."""

    def __init__(self, cfg: AdmittanceConfig):
        self.cfg = cfg
        self.v = (0.0, 0.0)  # the virtual mass's planar velocity in F_R
        self.out = Twist()

    def reset(self) -> None:
        self.v = (0.0, 0.0)
        self.out = Twist()

    def step(self, force: tuple[float, float], dt: float) -> Twist:
        """Advance by `dt` seconds under `force` (F_R); returns the limited command."""
        fx, fy = float(force[0]), float(force[1])
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(dt)) or dt < 0:
            raise ValueError(f"admittance step needs a finite force and dt >= 0, "
                             f"got {force}, {dt}")
        m, d = self.cfg.mass, self.cfg.damping
        vx = (m * self.v[0] + fx * dt) / (m + d * dt)
        vy = (m * self.v[1] + fy * dt) / (m + d * dt)
        speed = math.hypot(vx, vy)
        lim = self.cfg.limits
        if speed < 1e-6:
            wish = Twist()
        else:
            heading = math.atan2(vy, vx)
            forward = max(0.0, speed * math.cos(heading))
            wish = Twist(forward, self.cfg.lateral_gain * speed * math.sin(heading),
                         self.cfg.heading_gain * heading)
        self.out = limit(wish, self.out, lim, dt)
        # F_R turns with the robot: express the virtual velocity in the new heading
        yaw = self.out.wz * dt
        c, s = math.cos(yaw), math.sin(yaw)
        self.v = (c * vx + s * vy, -s * vx + c * vy)
        return self.out
