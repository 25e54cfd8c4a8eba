"""A vectorized ray caster for pinhole cameras in a `Scene`, and a depth-sensor model.

Each ray is tested against the floor and ceiling planes and each solid, all rays of a solid
at once. Two savings keep it fast without per-pixel Python: a solid is only tested on the
image window its corners project into, and an axis-aligned box whose slabs contain the camera
on all axes but one (a wall seen from inside the hallway) is one plane test, not six.

Depth is optical z (what RealSense and LiDAR depth maps hold), 0 where nothing is within
range. The sensor model adds noise growing with depth squared, random and edge dropouts
(zeros), and minimum / maximum range.

Example:
    >>> from coego_nav.sim.scene import hallway
    >>> from coego_nav.geometry import CameraMount
    >>> r = Renderer(hallway(seed=0))
    >>> pose = camera_pose(0.6, 0.0, 0.0, CameraMount(height=0.4))
    >>> depth, labels = r.render(K_D435_SIM, pose)
    >>> depth.shape, labels.dtype.name
    ((240, 424), 'uint8')
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coego_nav.depth import pixel_rays
from coego_nav.geometry import CameraMount, Intrinsics, make_transform, rot_z
from coego_nav.sim.scene import PALETTE, Box, Scene

#: The robot's D435i at 424x240 (the sim default; the sensor also streams 848x480).
K_D435_SIM = Intrinsics(212.0, 212.0, 211.5, 119.5, 424, 240)
LABELS = ["none", "floor", "ceiling"] + sorted(set(PALETTE) - {"floor", "ceiling"})
LABEL_ID = {name: i for i, name in enumerate(LABELS)}
_LUT = np.array([PALETTE.get(name, (0, 0, 0)) for name in LABELS], np.uint8)


def camera_pose(x: float, y: float, yaw: float, mount: CameraMount) -> np.ndarray:
    """T_world_optical for a camera mounted (`mount`) on a body at (x, y, yaw) on the floor."""
    t_world_base = make_transform(rot_z(yaw), (x, y, 0.0))
    return t_world_base @ mount.T_base_optical()


def colorize(labels: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
    """Flat colour by label (H x W x 3 uint8), darkened a little with distance."""
    rgb = _LUT[labels]
    if depth is not None:
        shade = np.clip(1.0 - 0.06 * np.nan_to_num(depth), 0.5, 1.0)[..., None]
        rgb = (rgb * shade).astype(np.uint8)
    return rgb


@dataclass
class _Prepared:
    kind: str
    label: int
    center: np.ndarray
    rot: np.ndarray | None  # world-from-local for rotated boxes, None if axis-aligned
    half: np.ndarray
    corners: np.ndarray
    solid: object


class Renderer:
    """Ray casting of one scene. Not thread-safe (it caches rays per camera)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self._rays: dict[Intrinsics, np.ndarray] = {}
        self._solids: list[_Prepared] = []
        for s in scene.solids:
            label = LABEL_ID.get(s.label, LABEL_ID["box"])
            if isinstance(s, Box):
                rot = s.rotation()
                aligned = abs(s.tilt) < 1e-9 and abs(math.sin(2 * s.yaw)) < 1e-9
                half = np.asarray(s.size, float) / 2
                if aligned and abs(math.cos(s.yaw)) < 0.5:  # turned by 90 degrees
                    half = half[[1, 0, 2]]
                self._solids.append(_Prepared("box", label, np.asarray(s.center, float),
                                              None if aligned else rot, half, s.corners(), s))
            else:
                self._solids.append(_Prepared("cyl", label, np.array([s.x, s.y, 0.0]), None,
                                              np.array([s.radius, s.z0, s.z1]), s.corners(), s))

    def rays(self, k: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the optical rays with z = 1, as two contiguous float32 planes."""
        rays = self._rays.get(k)
        if rays is None:
            full = pixel_rays(k)
            rays = self._rays[k] = (np.ascontiguousarray(full[..., 0], np.float32),
                                    np.ascontiguousarray(full[..., 1], np.float32))
        return rays

    def render(self, k: Intrinsics, t_world_optical: np.ndarray, max_range: float = 8.0
               ) -> tuple[np.ndarray, np.ndarray]:
        """(depth float32 m, labels uint8) seen by a camera at `t_world_optical`."""
        rot = t_world_optical[:3, :3]
        origin = t_world_optical[:3, 3].astype(np.float64)
        rx, ry = self.rays(k)
        # world direction per unit optical depth, one contiguous plane per axis
        d = tuple(np.float32(rot[a, 0]) * rx + np.float32(rot[a, 1]) * ry + np.float32(rot[a, 2])
                  for a in range(3))
        dz = d[2]
        floor = dz < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(floor, np.float32(-origin[2]), np.float32(self.scene.ceiling - origin[2]))
            t /= dz  # dz = 0: inf (the camera is between floor and ceiling)
        labels = np.where(floor, np.uint8(LABEL_ID["floor"]), np.uint8(LABEL_ID["ceiling"]))
        opt_from_world = rot.T
        for p in self._solids:
            window = self._window(k, p, origin, opt_from_world, max_range)
            if window is None:
                continue
            dw = tuple(plane[window] for plane in d)
            hit = self._box(p, origin, dw) if p.kind == "box" else \
                self._cylinder(p, origin, dw)
            tw = t[window]  # views: updated in place
            closer = hit < tw
            np.copyto(tw, hit, where=closer)
            np.copyto(labels[window], np.uint8(p.label), where=closer)
        far = t > max_range
        t[far] = 0.0
        labels[far] = 0
        return t, labels

    # -- culling --------------------------------------------------------------------------
    @staticmethod
    def _window(k: Intrinsics, p: _Prepared, origin, opt_from_world, max_range):
        rel = p.corners - origin
        lo, hi = p.corners.min(axis=0), p.corners.max(axis=0)
        gap = np.maximum(0, np.maximum(lo - origin, origin - hi))
        if float(np.sqrt(gap @ gap)) > max_range:
            return None  # wholly out of range
        c = rel @ opt_from_world.T
        if (c[:, 2] <= 0.05).any():
            if (c[:, 2] <= 0.05).all():
                return None  # wholly behind the camera
            return slice(None), slice(None)  # straddles the image plane: test every ray
        u = k.fx * c[:, 0] / c[:, 2] + k.cx
        v = k.fy * c[:, 1] / c[:, 2] + k.cy
        u0, u1 = max(0, int(math.floor(u.min()))), min(k.width, int(math.ceil(u.max())) + 1)
        v0, v1 = max(0, int(math.floor(v.min()))), min(k.height, int(math.ceil(v.max())) + 1)
        if u0 >= u1 or v0 >= v1:
            return None
        return slice(v0, v1), slice(u0, u1)

    # -- intersections ------------------------------------------------------------------------
    @staticmethod
    def _box(p: _Prepared, origin, d) -> np.ndarray:
        o = origin - p.center
        if p.rot is not None:  # into the box's frame: o' = R^T o, d' = R^T d
            o = p.rot.T @ o
            r = p.rot.astype(np.float32)
            d = tuple(r[0, a] * d[0] + r[1, a] * d[1] + r[2, a] * d[2] for a in range(3))
        h = p.half
        outside = np.abs(o) > h
        inf = np.float32(np.inf)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if outside.sum() == 1:  # a wall from inside the hallway: one face can be hit
                a = int(np.flatnonzero(outside)[0])
                t = np.float32(math.copysign(h[a], o[a]) - o[a]) / d[a]
                ok = t > 0
                for b in {0, 1, 2} - {a}:
                    ok &= np.abs(np.float32(o[b]) + t * d[b]) <= np.float32(h[b])
                t[~ok] = inf
                return t
            tmin = tmax = None
            for a in range(3):
                t1 = np.float32(-h[a] - o[a]) / d[a]
                t2 = np.float32(h[a] - o[a]) / d[a]
                lo, hi = np.fmin(t1, t2), np.fmax(t1, t2)
                tmin = lo if tmin is None else np.fmax(tmin, lo)
                tmax = hi if tmax is None else np.fmin(tmax, hi)
        miss = (tmax < tmin) | (tmax <= 0)
        tmin[miss] = inf
        return np.maximum(tmin, 0, out=tmin)

    @staticmethod
    def _cylinder(p: _Prepared, origin, d) -> np.ndarray:
        r, z0, z1 = p.half
        ox, oy, oz = origin[0] - p.center[0], origin[1] - p.center[1], origin[2]
        dx, dy, dz = d
        inf = np.float32(np.inf)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            a = dx * dx + dy * dy
            b = np.float32(2 * ox) * dx + np.float32(2 * oy) * dy
            c = np.float32(ox * ox + oy * oy - r * r)
            disc = b * b - 4 * a * c
            ts = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
            zs = np.float32(oz) + ts * dz
            best = np.where((disc >= 0) & (ts > 0) & (zs >= z0) & (zs <= z1), ts, inf)
            for zc in (z0, z1):
                tc = np.float32(zc - oz) / dz
                xc, yc = np.float32(ox) + tc * dx, np.float32(oy) + tc * dy
                cap = np.where((tc > 0) & (xc * xc + yc * yc <= r * r), tc, inf)
                best = np.fmin(best, cap)
        return best


@dataclass
class SensorModel:
    """What a real depth sensor does to a perfect depth map."""

    noise_k: float = 0.002  # sigma = noise_k * z^2 (m): ~2 mm at 1 m, 3 cm at 4 m (D435-like)
    dropout: float = 0.01  # random zeros
    edge_dropout: float = 0.06  # zero a pixel where depth jumps by more than this fraction
    min_range: float = 0.2
    max_range: float = 6.0
    seed: int = 0

    def __post_init__(self):
        self._rng = np.random.default_rng(self.seed)
        self._bank: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def _noise(self, shape) -> tuple[np.ndarray, np.ndarray]:
        """Normal and uniform samples drawn once per shape (random numbers cost more than the
        rest of a frame), read at a random offset per frame."""
        bank = self._bank.get(shape)
        n = int(np.prod(shape))
        if bank is None:
            bank = self._bank[shape] = (
                self._rng.standard_normal(4 * n).astype(np.float32),
                self._rng.random(4 * n, dtype=np.float32))
        off = int(self._rng.integers(0, 3 * n))
        return bank[0][off:off + n].reshape(shape), bank[1][off:off + n].reshape(shape)

    def apply(self, depth: np.ndarray) -> np.ndarray:
        z = depth.astype(np.float32, copy=True)
        gauss, uniform = self._noise(z.shape)
        z += np.float32(self.noise_k) * z * z * gauss
        jump = np.zeros(z.shape, bool)
        if self.edge_dropout > 0:
            dx = np.abs(np.diff(z, axis=1)) > np.float32(self.edge_dropout) * z[:, 1:]
            dy = np.abs(np.diff(z, axis=0)) > np.float32(self.edge_dropout) * z[1:, :]
            jump[:, 1:] |= dx
            jump[1:, :] |= dy
        truth = depth  # the range gate acts on the true distance: no reading beyond it
        bad = jump | (uniform < self.dropout) | (truth < self.min_range) | \
            (truth > self.max_range)
        z[bad] = 0.0
        return z
