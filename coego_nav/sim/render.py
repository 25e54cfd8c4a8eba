"""A vectorized ray caster for pinhole cameras in a `Scene`, and a depth-sensor model.

Each ray is tested against the floor and ceiling planes and each solid, all rays of a solid
at once. Savings keep it fast without per-pixel Python, none of them changing a pixel:
- a solid is only tested on the image window it projects into (cut just in front of the lens
  where it reaches behind the camera, so a wall along the left fills the left of the image);
- an axis-aligned box whose slabs contain the camera on all axes but one (a wall seen from
  inside the hallway) is one plane test, not six, and a box from floor to ceiling needs no
  height test on it (the floor or ceiling is hit first);
- the floor and ceiling are kept per camera tilt and height, which a body turning and moving
  on the floor does not change; labels are only worked out for a camera that shows colour.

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

import functools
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
    return t_world_base @ _base_optical(mount)


@functools.lru_cache(maxsize=64)
def _base_optical(mount: CameraMount) -> np.ndarray:
    """A mount's T_base_optical, worked out once: a camera keeps its mount for many frames."""
    t = mount.T_base_optical()
    t.flags.writeable = False
    return t


_SHADE_PER_M = 0.06  # colour darkens by 6% per metre of depth, down to half
_SHADE_BINS_PER_M = 1000  # the shading table's depth step: 1 mm, under one level of colour


@functools.cache
def _shaded_lut() -> np.ndarray:
    """Every label's colour at every millimetre of depth, (labels x bins, 3) uint8: one
    gather per frame instead of a float multiply of every channel (4x faster at 424x240)."""
    depth = np.arange(int(0.5 / _SHADE_PER_M * _SHADE_BINS_PER_M) + 2) / _SHADE_BINS_PER_M
    shade = np.clip(1.0 - _SHADE_PER_M * depth, 0.5, 1.0)
    table = (_LUT[:, None, :] * shade[None, :, None]).astype(np.uint8).reshape(-1, 3)
    table.flags.writeable = False
    return table


def colorize(labels: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
    """Flat colour by label (H x W x 3 uint8), darkened a little with distance (NaN depth:
    not darkened)."""
    if depth is None:
        return _LUT[labels]
    table = _shaded_lut()
    bins = len(table) // len(_LUT)
    index = np.multiply(depth, np.float32(_SHADE_BINS_PER_M), dtype=np.float32)
    np.fmax(index, np.float32(0.0), out=index)  # NaN -> 0: fmax keeps the number
    np.minimum(index, np.float32(bins - 1), out=index)
    flat = index.astype(np.int32)
    flat += np.asarray(labels, np.int32) * np.int32(bins)
    return np.take(table, flat, axis=0)


#: The 12 edges of a box (and of a cylinder's bounding box) as pairs of corner indices: the
#: corners are numbered by their signs (x, y, z), so an edge joins two numbers one bit apart.
_EDGES = np.array([(i, i | bit) for bit in (4, 2, 1) for i in range(8) if not i & bit])
#: Where a solid reaching behind the camera is cut (optical z, m): rays are not tested for
#: hits nearer than this (a camera is never 0.1 mm from a solid).
_CUT = 1e-4


def _clamp_int(x: float) -> int:
    """A pixel bound as an int; a point cut just in front of the lens projects far off the image."""
    return int(min(max(x, -1e9), 1e9))


@dataclass
class _Prepared:
    kind: str
    label: int
    center: np.ndarray
    rot: np.ndarray | None  # world-from-local for rotated boxes, None if axis-aligned
    half: np.ndarray
    corners: np.ndarray
    solid: object
    # the axes whose bounds need no test: an axis-aligned box from floor to ceiling cannot be
    # hit above or below itself without the floor or ceiling being hit first
    implied: frozenset = frozenset()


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
                center = np.asarray(s.center, float)
                full_height = aligned and center[2] - half[2] <= 1e-9 and \
                    center[2] + half[2] >= scene.ceiling - 1e-9
                self._solids.append(_Prepared("box", label, center, None if aligned else rot,
                                              half, s.corners(), s,
                                              frozenset({2}) if full_height else frozenset()))
            else:
                self._solids.append(_Prepared("cyl", label, np.array([s.x, s.y, 0.0]), None,
                                              np.array([s.radius, s.z0, s.z1]), s.corners(), s))
        # all solids' corners at once, for culling every solid with one product per frame
        self._corners = np.stack([p.corners for p in self._solids]) if self._solids else \
            np.zeros((0, 8, 3))
        self._lo, self._hi = self._corners.min(axis=1), self._corners.max(axis=1)
        self._planes: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def rays(self, k: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the optical rays with z = 1, as two contiguous float32 planes."""
        rays = self._rays.get(k)
        if rays is None:
            full = pixel_rays(k)
            rays = self._rays[k] = (np.ascontiguousarray(full[..., 0], np.float32),
                                    np.ascontiguousarray(full[..., 1], np.float32))
        return rays

    def render(self, k: Intrinsics, t_world_optical: np.ndarray, max_range: float = 8.0,
               with_labels: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """(depth float32 m, labels uint8) seen by a camera at `t_world_optical`; labels are
        None with `with_labels=False` (a camera without colour needs no labels)."""
        rot = t_world_optical[:3, :3]
        origin = t_world_optical[:3, 3].astype(np.float64)
        rx, ry = self.rays(k)
        dz, floor_t, floor_labels = self._floor_and_ceiling(k, rot[2], float(origin[2]))
        t = floor_t.copy()
        labels = floor_labels.copy() if with_labels else None
        # world direction per unit optical depth, one contiguous plane per axis
        d = tuple(self._direction(rot[a], rx, ry) for a in range(2)) + (dz,)
        for p, window in zip(self._solids, self._windows(k, origin, rot.T, max_range)):
            if window is None:
                continue
            dw = tuple(plane[window] for plane in d)
            hit = self._box(p, origin, dw) if p.kind == "box" else \
                self._cylinder(p, origin, dw)
            tw = t[window]  # views: updated in place
            closer = hit < tw
            np.copyto(tw, hit, where=closer)
            if labels is not None:
                np.copyto(labels[window], np.uint8(p.label), where=closer)
        far = t > max_range
        np.copyto(t, np.float32(0.0), where=far)
        if labels is not None:
            np.copyto(labels, np.uint8(0), where=far)
        return t, labels

    @staticmethod
    def _direction(world_row: np.ndarray, rx: np.ndarray, ry: np.ndarray) -> np.ndarray:
        """One world axis of the rays' directions, per unit optical depth."""
        out = np.multiply(np.float32(world_row[0]), rx)
        out += np.multiply(np.float32(world_row[1]), ry)
        out += np.float32(world_row[2])
        return out

    def _floor_and_ceiling(self, k: Intrinsics, world_z_row: np.ndarray, height: float):
        """(world z per unit depth, depth, labels) of the floor and ceiling alone, kept per
        camera tilt and height: a body that only moves and turns on the floor (the robot, a
        user walking upright) sees the same floor and ceiling in every frame."""
        key = (k, world_z_row.tobytes(), height)
        cached = self._planes.get(key)
        if cached is None:
            rx, ry = self.rays(k)
            dz = self._direction(world_z_row, rx, ry)
            floor = dz < 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(floor, np.float32(-height), np.float32(self.scene.ceiling - height))
                t /= dz  # dz = 0: inf (the camera is between floor and ceiling)
            labels = np.where(floor, np.uint8(LABEL_ID["floor"]), np.uint8(LABEL_ID["ceiling"]))
            for a in (dz, t, labels):
                a.flags.writeable = False
            if len(self._planes) >= 16:  # postures change now and then, not every frame
                self._planes.clear()
            cached = self._planes[key] = (dz, t, labels)
        return cached

    # -- culling --------------------------------------------------------------------------
    def _windows(self, k: Intrinsics, origin, opt_from_world, max_range) -> list:
        """Per solid, the image window it projects into: (rows, cols) slices, or None where
        it is wholly out of range, behind the camera or off the image.

        A solid that reaches behind the camera (a wall running past it) is cut at a plane just
        in front of the lens, so that a wall along the left fills the left of the image only."""
        gap = np.maximum(0, np.maximum(self._lo - origin, origin - self._hi))
        in_range = np.sqrt((gap * gap).sum(axis=1)) <= max_range
        c = (self._corners - origin) @ opt_from_world.T  # N x 8 x 3, optical frame
        z = c[..., 2]
        front = z > 0.05
        # where the solid's edges cross the cutting plane, next to its corners in front of it
        a, b = c[:, _EDGES[:, 0]], c[:, _EDGES[:, 1]]
        za, zb = a[..., 2], b[..., 2]
        crossing = (za - _CUT) * (zb - _CUT) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(crossing, (_CUT - za) / (zb - za), 0.0)[..., None]
            points = np.concatenate([c, a + s * (b - a)], axis=1)  # N x 20 x 3
            used = np.concatenate([z >= _CUT, crossing], axis=1)[..., None]
            depth = np.where(used, np.maximum(points[..., 2:], _CUT), 1.0)
            uv = points[..., :2] / depth * (k.fx, k.fy) + (k.cx, k.cy)  # N x 20 x (u, v)
        lo = np.floor(np.where(used, uv, np.inf).min(axis=1)).tolist()
        hi = np.ceil(np.where(used, uv, -np.inf).max(axis=1)).tolist()
        some = front.any(axis=1).tolist()
        windows = []
        for i, ok in enumerate(in_range.tolist()):
            if not ok or not some[i]:
                windows.append(None)  # wholly out of range, or wholly behind the camera
                continue
            (u0, v0), (u1, v1) = lo[i], hi[i]
            c0, c1 = max(0, _clamp_int(u0)), min(k.width, _clamp_int(u1) + 1)
            r0, r1 = max(0, _clamp_int(v0)), min(k.height, _clamp_int(v1) + 1)
            windows.append((slice(r0, r1), slice(c0, c1)) if c0 < c1 and r0 < r1 else None)
        return windows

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
                miss = t <= 0
                for b in sorted({0, 1, 2} - {a} - p.implied):
                    across = np.multiply(t, d[b])  # where on the face's plane the ray lands
                    across += np.float32(o[b])
                    miss |= np.abs(across, out=across) > np.float32(h[b])
                np.copyto(t, inf, where=miss)  # a ray parallel to the face has t = inf already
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
        noise = np.multiply(np.float32(self.noise_k), z)  # k z^2 g, in place: a frame is
        noise *= z  # written a few times, not allocated a few times
        noise *= gauss
        z += noise
        truth = depth  # the range gate acts on the true distance: no reading beyond it
        bad = uniform < self.dropout
        bad |= truth < self.min_range
        bad |= truth > self.max_range
        if self.edge_dropout > 0:  # on the flat image, where both neighbours are contiguous
            edge = np.float32(self.edge_dropout)
            width = z.shape[1]
            flat, flat_bad = z.reshape(-1), bad.reshape(-1)
            for step in (1, width):  # the next pixel in the row, the one below
                jump = np.subtract(flat[step:], flat[:-step])
                np.abs(jump, out=jump)
                jumped = jump > np.multiply(edge, flat[step:])
                if step == 1:
                    jumped[width - 1::width] = False  # a row's last pixel and the next row's first
                flat_bad[step:] |= jumped
        np.copyto(z, np.float32(0.0), where=bad)
        return z
