"""The simulated robot and user, and their contacts with the scene.

- `SimRobot`: planar kinematics under the Go2's physical limits; it follows the arbiter's
  command as fast as its accelerations allow (a command to stop is not a stop).
- `SimUser`: follows the harness point behind and beside the robot (behind it, on its track,
  when told to go single file), reacting with a lag, at most at a walking speed, the chest
  facing the robot's heading (the handle is rigid); a vertical capsule of the user's height
  and shoulder width; posture episodes where the chest camera pitches down 30-45 degrees for
  1-3 s (the paper's failure); and a listener (`heed`): a warning heard whole that names
  head or chest height makes the user, a reaction time later, duck (head) or turn the
  shoulders to pass side-on (chest) for a while; the pair's path is the robot's either way.
- `Contacts`: distinct contacts of each body with each solid (which one, at what height).

Example:
    >>> robot = SimRobot(0.0, 0.0, 0.0)
    >>> for _ in range(100): robot.step(Twist(0.8, 0.0, 0.0), 0.01)
    >>> round(robot.vx, 2), round(robot.x, 2)
    (0.8, 0.64)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from coego_nav.messages import Twist, height_band
from coego_nav.sim.scene import Scene, _bounds


def _approach(v: float, target: float, up: float, down: float) -> float:
    step = up if abs(target) > abs(v) and target * v >= 0 else down
    return v + max(-step, min(step, target - v))


@dataclass
class SimRobot:
    """The Go2 on the floor: pose (x, y, yaw) and body velocities (vx, vy, wz)."""

    x: float
    y: float
    yaw: float
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0
    accel: float = 2.0  # m/s^2 speeding up
    decel: float = 3.0  # m/s^2 braking: a quadruped stops in about a body length at a trot
    yaw_accel: float = 6.0
    half_length: float = 0.35
    half_width: float = 0.155
    body_height: float = 0.45

    def step(self, cmd: Twist, dt: float) -> None:
        self.vx = _approach(self.vx, cmd.vx, self.accel * dt, self.decel * dt)
        self.vy = _approach(self.vy, cmd.vy, self.accel * dt, self.decel * dt)
        self.wz = _approach(self.wz, cmd.wz, self.yaw_accel * dt, self.yaw_accel * dt)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        self.x += (c * self.vx - s * self.vy) * dt
        self.y += (s * self.vx + c * self.vy) * dt
        self.yaw += self.wz * dt

    @property
    def speed(self) -> float:
        return math.hypot(self.vx, self.vy)

    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)


TURN_RATE = 3.0  # rad/s, about 170 deg/s: a walking person's quickest turn of the torso
# The listener's response to a warning it heard whole (modelling assumptions, fixed before
# any study ran with them, not tuned): after `reaction_s`, for HEED_S (about the 1.6 m
# warning zone and the body's length past it at a slow walk), a head-height warning makes
# the user duck by DUCK_M (knees and neck bent), a chest-height one turn the shoulders and
# pass side-on, so the body's half-width is half the chest's depth (CHEST_DEPTH_M, an adult's
# ~0.25 m, against shoulders of ~0.46 m). A rigid handle leaves no room to step aside.
HEED_S = 4.0
DUCK_M = 0.30
CHEST_DEPTH_M = 0.26


@dataclass
class SimUser:
    """A person holding the harness: follows the point `leash` (x back, y side, in the robot's
    frame; y = 0 while `single_file`) with a reaction lag. The handle is rigid, so the chest
    turns with the robot's heading, not toward each step: sidestepping with the robot, the
    user keeps facing the way it faces."""

    x: float
    y: float
    heading: float
    height: float
    shoulder_width: float = 0.46
    leash: tuple[float, float] = (-0.9, -0.3)
    lag_s: float = 0.3
    max_speed: float = 1.4
    accel: float = 1.2
    gain: float = 4.0  # 1/s: how briskly the gap to the harness point is closed
    speed: float = 0.0
    pitch: float = 0.0  # chest camera pitch from posture, radians, + = down
    bends: list = field(default_factory=list)  # (start, end, pitch) episodes
    single_file: bool = False  # told to step in behind the robot: on its track, not beside
    reaction_s: float = 1.0  # from the end of a heard warning to the response
    heeding: list = field(default_factory=list)  # (start, end, band, side) responses
    duck: float = 0.0  # m the head is lowered now
    side_on: bool = False  # shoulders turned to pass a chest-height hazard
    _history: deque = field(default_factory=lambda: deque(maxlen=400))

    @property
    def radius(self) -> float:
        return (CHEST_DEPTH_M if self.side_on else self.shoulder_width) / 2

    @property
    def chest_height(self) -> float:
        return 0.72 * self.height

    @property
    def top(self) -> float:
        """The top of the head now (lower while ducking)."""
        return self.height - self.duck

    def heed(self, t: float, band: str, side: str) -> None:
        """A warning naming `band` (head / torso) and `side` was heard whole at `t`."""
        if band in ("head", "torso"):
            start = t + self.reaction_s
            self.heeding.append((start, start + HEED_S, band, side))

    def step(self, t: float, robot: SimRobot, dt: float) -> None:
        self._history.append((t, robot.x, robot.y, robot.yaw))
        past = self._history[0]
        for entry in self._history:  # where the robot was `lag_s` ago
            if entry[0] <= t - self.lag_s:
                past = entry
            else:
                break
        _, rx, ry, ryaw = past
        self._respond(t)
        c, s = math.cos(ryaw), math.sin(ryaw)
        back, side = self.leash[0], 0.0 if self.single_file else self.leash[1]
        tx = rx + c * back - s * side
        ty = ry + s * back + c * side
        gx, gy = tx - self.x, ty - self.y
        gap = math.hypot(gx, gy)
        want = min(self.max_speed, self.gain * gap)
        self.speed = _approach(self.speed, want, self.accel * dt, 3 * self.accel * dt)
        err = (ryaw - self.heading + math.pi) % (2 * math.pi) - math.pi
        self.heading += max(-TURN_RATE * dt, min(TURN_RATE * dt, err))
        if gap > 0.05:
            toward = math.atan2(gy, gx)
            move = self.speed * dt
            self.x += math.cos(toward) * move
            self.y += math.sin(toward) * move
        self.pitch = next((p for a, b, p in self.bends if a <= t < b), 0.0)

    def _respond(self, t: float) -> None:
        active = [(band, side) for a, b, band, side in self.heeding if a <= t < b]
        self.heeding = [h for h in self.heeding if h[1] > t]
        self.duck = DUCK_M if any(band == "head" for band, _ in active) else 0.0
        self.side_on = any(band == "torso" for band, _ in active)

    def pose(self) -> tuple[float, float, float, float]:
        return (self.x, self.y, self.heading, self.pitch)


def bending_episodes(rng: np.random.Generator, duration: float, mean_gap_s: float = 15.0
                     ) -> list[tuple[float, float, float]]:
    """Random posture episodes: (start, end, pitch) with pitch 30-45 degrees for 1-3 s."""
    out, t = [], float(rng.exponential(mean_gap_s))
    while t < duration:
        length = float(rng.uniform(1.0, 3.0))
        out.append((t, t + length, math.radians(float(rng.uniform(30.0, 45.0)))))
        t += length + float(rng.exponential(mean_gap_s))
    return out


@dataclass(frozen=True)
class Contact:
    """One distinct contact: who touched what, when, where, and at what height."""

    t: float
    body: str  # robot | user
    solid: str
    label: str
    x: float
    y: float
    height: float
    band: str


class Contacts:
    """Counts distinct contacts: a contact starts when a body touches a solid and ends when
    it has been clear of it by `release` metres."""

    def __init__(self, scene: Scene, spacing: float = 0.03, release: float = 0.05):
        self.solids = []
        for s in scene.solids:
            lo, hi = _bounds(s)
            pts = s.sample(spacing)
            pts = pts[np.argsort(pts[:, 0], kind="stable")]  # by x: a query takes a window
            self.solids.append((s, pts, np.ascontiguousarray(pts[:, 0]), lo, hi))
        self.release = release
        self._below: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] = {}
        self.touching: set[tuple[str, int]] = set()
        self.blocked: set[tuple[str, str]] = set()  # ("robot"|"user", "any") while in contact
        self.contacts: list[Contact] = []
        self.min_clearance = {"robot": math.inf, "user": math.inf}

    def check(self, t: float, robot: SimRobot, user: SimUser | None) -> list[Contact]:
        self.blocked.clear()
        new = []
        new += self._check_robot(t, robot)
        if user is not None:
            new += self._check_user(t, user)
        self.contacts += new
        return new

    def _near(self, x, y, reach, top):
        """(index, solid, its sample points no higher than `top` within `reach` of (x, y)
        along x and y), in the order of the solid's samples."""
        for i, (s, pts, xs, lo, hi) in enumerate(self.solids):
            if lo[0] - reach <= x <= hi[0] + reach and lo[1] - reach <= y <= hi[1] + reach:
                low, low_xs = self._below_top(i, pts, top)
                a, b = np.searchsorted(low_xs, (x - reach, x + reach))
                window = low[a:b]
                yield i, s, window[np.abs(window[:, 1] - y) <= reach]

    def _below_top(self, i, pts, top) -> tuple[np.ndarray, np.ndarray]:
        """A solid's samples no higher than `top` (a body's height: fixed per trial), kept:
        a wall's are a hundred thousand points, and most of a query's work was dropping
        those above the robot."""
        key = (i, float(top))
        kept = self._below.get(key)
        if kept is None:
            low = pts[pts[:, 2] <= top]
            kept = self._below[key] = (low, np.ascontiguousarray(low[:, 0]))
        return kept

    def _episode(self, key, touching: bool, clear: float) -> bool:
        """True when this is the start of a contact."""
        if touching:
            if key not in self.touching:
                self.touching.add(key)
                return True
        elif clear > self.release:
            self.touching.discard(key)
        return False

    def _check_robot(self, t, robot: SimRobot) -> list[Contact]:
        out = []
        c, s = math.cos(robot.yaw), math.sin(robot.yaw)
        reach = robot.half_length + 0.5
        for i, solid, low in self._near(robot.x, robot.y, reach, robot.body_height):
            if len(low) == 0:
                continue
            dx, dy = low[:, 0] - robot.x, low[:, 1] - robot.y
            lx, ly = c * dx + s * dy, -s * dx + c * dy  # into the robot's frame
            ex = np.maximum(np.abs(lx) - robot.half_length, 0)
            ey = np.maximum(np.abs(ly) - robot.half_width, 0)
            gap = np.hypot(ex, ey)
            clear = float(gap.min())
            self.min_clearance["robot"] = min(self.min_clearance["robot"], clear)
            hit = clear <= 0.0
            if hit:
                self.blocked.add(("robot", "any"))
            if self._episode(("robot", i), hit, clear):
                k = int(np.argmin(gap))
                out.append(Contact(t, "robot", solid.name or solid.label, solid.label,
                                   float(low[k, 0]), float(low[k, 1]), float(low[k, 2]), "legs"))
        return out

    def _check_user(self, t, user: SimUser) -> list[Contact]:
        out = []
        reach = user.radius + 0.5
        for i, solid, body in self._near(user.x, user.y, reach, user.top):
            if len(body) == 0:
                continue
            gap = np.hypot(body[:, 0] - user.x, body[:, 1] - user.y) - user.radius
            clear = float(gap.min())
            if solid.label != "wall":
                self.min_clearance["user"] = min(self.min_clearance["user"], clear)
            hit = clear <= 0.0
            if hit:
                self.blocked.add(("user", "any"))
            if self._episode(("user", i), hit, clear):
                z = min(float(body[gap <= 0.0, 2].max()), user.top)  # highest point hit
                out.append(Contact(t, "user", solid.name or solid.label, solid.label,
                                   user.x, user.y, z, height_band(z, user.height)))
        return out
