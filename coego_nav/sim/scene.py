"""Scenes for the simulator: labelled solids on a floor under a ceiling, and the paper's hallway.

Solids are boxes (oriented by yaw and tilt: walls, cabinets, a slanted branch) and vertical
cylinders (poles, a lamp shade). World frame: x along the hallway, y to the left, z up, metres.
Scenes are validated before a run: overlapping or impossible solids, or a goal the robot
cannot reach, are errors with the solid's name, not a hang in the middle of a trial.

Example:
    >>> scene = hallway(seed=3)
    >>> sorted(s.label for s in scene.obstacles)
    ['branch', 'cabinet', 'cabinet', 'chair', 'lamp']
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
try:  # Python 3.11+; the robot's Python is 3.10
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

import numpy as np


class SceneError(ValueError):
    """A scene that cannot be simulated; the message names the solid and the problem."""


#: Flat colours (RGB) by label, for the rendered colour image and the plots.
PALETTE = {"floor": (150, 140, 130), "ceiling": (235, 235, 235), "wall": (200, 195, 185),
           "cabinet": (120, 80, 50), "chair": (60, 90, 160), "lamp": (230, 200, 60),
           "branch": (70, 130, 50), "pole": (90, 90, 90), "box": (170, 110, 110)}
#: Obstacles that block only the person: the robot passes under them.
PERSON_ONLY = {"lamp", "branch"}


@dataclass(frozen=True)
class Box:
    """A box of `size` (x, y, z extents) centred at `center`, turned by `yaw` about z and then
    tilted by `tilt` about its own y axis (a branch sloping down from a wall)."""

    label: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    tilt: float = 0.0
    name: str = ""

    def rotation(self) -> np.ndarray:
        """World-from-local rotation."""
        cy, sy, ct, st = math.cos(self.yaw), math.sin(self.yaw), math.cos(self.tilt), \
            math.sin(self.tilt)
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
        return rz @ ry

    def corners(self) -> np.ndarray:
        """The 8 corners in the world frame."""
        h = np.asarray(self.size) / 2
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return (signs * h) @ self.rotation().T + np.asarray(self.center)

    def sample(self, spacing: float = 0.03) -> np.ndarray:
        """Points filling the box (surface and inside), for contact tests."""
        h = np.asarray(self.size) / 2
        axes = [np.linspace(-v, v, max(2, int(2 * v / spacing) + 1)) for v in h]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        return grid @ self.rotation().T + np.asarray(self.center)


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder: axis at (x, y), `radius`, from `z0` up to `z1`."""

    label: str
    x: float
    y: float
    radius: float
    z0: float
    z1: float
    name: str = ""

    def corners(self) -> np.ndarray:
        r = self.radius
        return np.array([[self.x + sx * r, self.y + sy * r, z] for sx in (-1, 1)
                         for sy in (-1, 1) for z in (self.z0, self.z1)])

    def sample(self, spacing: float = 0.03) -> np.ndarray:
        rings = max(2, int(self.radius / spacing) + 1)
        pts = []
        for r in np.linspace(0, self.radius, rings):
            n = max(1, int(2 * math.pi * r / spacing))
            a = np.linspace(0, 2 * math.pi, n, endpoint=False)
            pts.append(np.stack([self.x + r * np.cos(a), self.y + r * np.sin(a)], 1))
        ring = np.concatenate(pts)
        zs = np.linspace(self.z0, self.z1, max(2, int((self.z1 - self.z0) / spacing) + 1))
        return np.concatenate([np.c_[ring, np.full(len(ring), z)] for z in zs])


Solid = Box | Cylinder


def _bounds(solid: Solid) -> tuple[np.ndarray, np.ndarray]:
    c = solid.corners()
    return c.min(axis=0), c.max(axis=0)


@dataclass
class Scene:
    """Solids, a ceiling, where the robot starts (x, y, yaw) and where it must go (x, y)."""

    solids: list[Solid]
    ceiling: float = 2.6
    start: tuple[float, float, float] = (0.6, 0.0, 0.0)
    goal: tuple[float, float] = (11.0, 0.0)
    name: str = "scene"
    seed: int | None = None
    meta: dict = field(default_factory=dict)

    @property
    def obstacles(self) -> list[Solid]:
        return [s for s in self.solids if s.label != "wall"]

    def validate(self, robot_radius: float = 0.25, user_height: float | None = None) -> None:
        """Raise `SceneError` for a scene that cannot be run as asked."""
        if not (isinstance(self.ceiling, (int, float)) and 0.5 < self.ceiling < 20):
            raise SceneError(f"{self.name}: ceiling must be in (0.5, 20) m, got {self.ceiling!r}")
        for s in self.solids:
            _check_solid(s, self.ceiling)
        obstacles = self.obstacles
        for i, a in enumerate(obstacles):
            for b in obstacles[i + 1:]:
                if _overlap(a, b):
                    raise SceneError(f"{self.name}: solids {_name(a)} and {_name(b)} overlap")
        if user_height is not None and user_height + 0.05 > self.ceiling:
            raise SceneError(f"{self.name}: a user of {user_height:.2f} m does not fit under "
                             f"the {self.ceiling:.2f} m ceiling")
        for where, (x, y) in (("start", self.start[:2]), ("goal", self.goal)):
            if _inside_any(self.solids, x, y, robot_radius):
                raise SceneError(f"{self.name}: the {where} ({x:.2f}, {y:.2f}) is inside or "
                                 f"against a solid")
        if not reachable(self, robot_radius):
            raise SceneError(f"{self.name}: the goal {self.goal} cannot be reached from the "
                             f"start by a robot of radius {robot_radius} m")

    # -- files --------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        def solid(s):
            if isinstance(s, Box):
                return {"type": "box", "label": s.label, "name": s.name, "center": list(s.center),
                        "size": list(s.size), "yaw": s.yaw, "tilt": s.tilt}
            return {"type": "cylinder", "label": s.label, "name": s.name, "x": s.x, "y": s.y,
                    "radius": s.radius, "z0": s.z0, "z1": s.z1}
        return {"name": self.name, "seed": self.seed, "ceiling": self.ceiling,
                "start": list(self.start), "goal": list(self.goal),
                "solids": [solid(s) for s in self.solids]}

    @classmethod
    def from_dict(cls, data: dict, where: str = "scene") -> Scene:
        try:
            solids = []
            for i, s in enumerate(data["solids"]):
                kind = s.get("type")
                args = {k: v for k, v in s.items() if k != "type"}
                if kind == "box":
                    args["center"], args["size"] = tuple(args["center"]), tuple(args["size"])
                    solids.append(Box(**args))
                elif kind == "cylinder":
                    solids.append(Cylinder(**args))
                else:
                    raise SceneError(f"{where}: solid {i} has unknown type {kind!r} "
                                     f"(box or cylinder)")
            return cls(solids, float(data.get("ceiling", 2.6)),
                       tuple(data.get("start", (0.6, 0.0, 0.0))),
                       tuple(data.get("goal", (11.0, 0.0))), data.get("name", where),
                       data.get("seed"))
        except SceneError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise SceneError(f"{where}: malformed scene: {exc}") from None


def load_scene(path: str | Path) -> Scene:
    """A scene from a JSON or TOML file (`solids = [{type = "box", ...}]`), validated."""
    path = Path(path)
    try:
        text = path.read_text()
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except OSError as exc:
        raise SceneError(f"{path}: cannot read: {exc}") from None
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise SceneError(f"{path}: not valid {path.suffix.lstrip('.') or 'JSON'}: {exc}") from None
    scene = Scene.from_dict(data, str(path))
    scene.validate()
    return scene


def _name(s: Solid) -> str:
    return s.name or s.label


def _check_solid(s: Solid, ceiling: float) -> None:
    if isinstance(s, Box):
        values = (*s.center, *s.size, s.yaw, s.tilt)
        ok = all(math.isfinite(v) for v in values) and min(s.size) > 0
        if not ok:
            raise SceneError(f"box {_name(s)}: sizes must be > 0 and all values finite")
    else:
        values = (s.x, s.y, s.radius, s.z0, s.z1)
        if not (all(math.isfinite(v) for v in values) and s.radius > 0 and s.z1 > s.z0):
            raise SceneError(f"cylinder {_name(s)}: radius > 0 and z1 > z0 required")
    lo, hi = _bounds(s)
    if lo[2] < -1e-6 or hi[2] > ceiling + 1e-6:
        raise SceneError(f"{_name(s)}: spans z {lo[2]:.2f}..{hi[2]:.2f} m, outside the floor "
                         f"(0) and the ceiling ({ceiling:.2f})")


def _overlap(a: Solid, b: Solid) -> bool:
    """Conservative: bounding boxes first, then sample points of one inside the other."""
    (alo, ahi), (blo, bhi) = _bounds(a), _bounds(b)
    if (ahi < blo).any() or (bhi < alo).any():
        return False
    pts = a.sample(0.05)
    return bool(contains(b, pts).any())


def contains(solid: Solid, pts: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Which points (N x 3) are inside `solid` grown by `margin`."""
    if isinstance(solid, Box):
        local = (pts - np.asarray(solid.center)) @ solid.rotation()
        return (np.abs(local) <= np.asarray(solid.size) / 2 + margin).all(axis=1)
    r = np.hypot(pts[:, 0] - solid.x, pts[:, 1] - solid.y)
    return (r <= solid.radius + margin) & (pts[:, 2] >= solid.z0 - margin) & \
        (pts[:, 2] <= solid.z1 + margin)


def footprint_grid(scene: Scene, resolution: float, max_height: float,
                   extent: tuple[float, float, float, float]) -> np.ndarray:
    """Boolean occupancy (x rows, y cols) of the solids that reach below `max_height`."""
    x0, x1, y0, y1 = extent
    xs = np.arange(x0, x1, resolution) + resolution / 2
    ys = np.arange(y0, y1, resolution) + resolution / 2
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    occ = np.zeros(gx.shape, bool)
    for s in scene.solids:
        lo, hi = _bounds(s)
        if lo[2] >= max_height:
            continue
        for z in np.linspace(max(lo[2], 0.0), min(hi[2], max_height), 4):
            pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], 1)
            occ |= contains(s, pts).reshape(gx.shape)
    return occ


def _extent(scene: Scene, pad: float = 1.0) -> tuple[float, float, float, float]:
    pts = np.concatenate([s.corners() for s in scene.solids] +
                         [np.array([[*scene.start[:2], 0], [*scene.goal, 0]])])
    return (pts[:, 0].min() - pad, pts[:, 0].max() + pad, pts[:, 1].min() - pad,
            pts[:, 1].max() + pad)


def _inside_any(solids, x: float, y: float, radius: float) -> bool:
    pts = np.array([[x, y, z] for z in (0.05, 0.2, 0.4)])
    return any(contains(s, pts, radius).any() for s in solids
               if _bounds(s)[0][2] < 0.45)


def reachable(scene: Scene, robot_radius: float = 0.25, resolution: float = 0.05) -> bool:
    """Is there a path on the floor from start to goal for a disc of `robot_radius` among the
    solids the robot would hit (those reaching below 0.45 m)?"""
    import cv2
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse import coo_matrix

    extent = _extent(scene)
    occ = footprint_grid(scene, resolution, 0.45, extent)
    grow = int(math.ceil(robot_radius / resolution))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
    blocked = cv2.dilate(occ.astype(np.uint8), kernel) > 0
    nx, ny = blocked.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    free = ~blocked
    rows, cols = [], []
    for a, b in (((slice(0, nx - 1), slice(None)), (slice(1, nx), slice(None))),
                 ((slice(None), slice(0, ny - 1)), (slice(None), slice(1, ny)))):
        ok = free[a] & free[b]
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(nx * ny, nx * ny))
    _, comp = connected_components(graph, directed=False)

    def cell(x, y):
        return (min(nx - 1, max(0, int((x - extent[0]) / resolution))),
                min(ny - 1, max(0, int((y - extent[2]) / resolution))))

    (si, sj), (gi, gj) = cell(*scene.start[:2]), cell(*scene.goal)
    return bool(free[si, sj] and free[gi, gj] and comp[si * ny + sj] == comp[gi * ny + gj])


# -- the paper's hallway ----------------------------------------------------------------------
HALL_LENGTH, HALL_WIDTH, WALL = 12.0, 2.2, 0.1


def hallway(seed: int, length: float = HALL_LENGTH, width: float = HALL_WIDTH,
            ceiling: float = 2.6) -> Scene:
    """The study's hallway: walls, two cabinets and a chair (block robot and person), a
    hanging lamp and a bent branch (block only the person), in a random order and on random
    sides, each leaving a gap the pair can walk through."""
    rng = np.random.default_rng(seed)
    half = width / 2
    solids: list[Solid] = [
        Box("wall", (length / 2, half + WALL / 2, ceiling / 2), (length + 2, WALL, ceiling),
            name="left wall"),
        Box("wall", (length / 2, -half - WALL / 2, ceiling / 2), (length + 2, WALL, ceiling),
            name="right wall"),
        Box("wall", (-0.5 - WALL / 2, 0.0, ceiling / 2), (WALL, width, ceiling), name="start wall"),
        Box("wall", (length + 0.5 + WALL / 2, 0.0, ceiling / 2), (WALL, width, ceiling),
            name="end wall"),
    ]
    kinds = ["cabinet", "cabinet", "chair", "lamp", "branch"]
    rng.shuffle(kinds)
    slots = np.linspace(3.0, length - 2.0, len(kinds)) + rng.uniform(-0.25, 0.25, len(kinds))
    for n, (kind, x) in enumerate(zip(kinds, slots, strict=True)):
        side = 1.0 if rng.random() < 0.5 else -1.0
        name = f"{kind} {n + 1}"
        if kind == "cabinet":  # against a wall, 0.8-0.9 m into a 2.2 m hallway
            depth = rng.uniform(0.8, 0.9)
            solids.append(Box(kind, (x, side * (half - depth / 2), 0.6), (0.5, depth, 1.2),
                              name=name))
        elif kind == "chair":  # off the wall: a seat and back, as one box
            y = side * rng.uniform(0.2, 0.45)
            solids.append(Box(kind, (x, y, 0.45), (0.5, 0.5, 0.9), yaw=rng.uniform(-0.4, 0.4),
                              name=name))
        elif kind == "lamp":  # hanging in the walking line: bottom at head height of 1.73 m
            y = rng.uniform(-0.35, 0.35)
            bottom = rng.uniform(1.45, 1.55)
            solids.append(Cylinder(kind, x, y, 0.22, bottom, bottom + 0.3, name=name))
        else:  # a branch from a wall, sloping down into the hallway at chest height
            reach = rng.uniform(1.1, 1.3)
            z_wall, z_tip = rng.uniform(1.35, 1.45), rng.uniform(1.15, 1.25)
            tilt = math.atan2(z_wall - z_tip, reach)
            y_mid = side * (half - reach / 2)
            length_b = math.hypot(reach, z_wall - z_tip)
            # local x along the branch: yaw turns it across the hallway, tilt slopes it down
            yaw = -side * math.pi / 2
            solids.append(Box(kind, (x, y_mid, (z_wall + z_tip) / 2), (length_b, 0.08, 0.08),
                              yaw=yaw, tilt=tilt, name=name))
    scene = Scene(solids, ceiling, (1.2, 0.0, 0.0), (length - 0.6, 0.0), f"hallway-{seed}",
                  seed)
    return scene
