"""Depth frames and depth-image -> point-cloud conversion.

A `DepthFrame` keeps the sensor's array as it arrived (`uint16` in `depth_scale` metres per
unit, RealSense z16, or `float32` metres) and is validated once, at ingest. Converting a full
848x480 z16 image to float metres costs more than the sentinel's whole budget, so consumers
that only compare against thresholds convert their thresholds instead (`metres_to_raw`).

Example:
    >>> k = Intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
    >>> frame = DepthFrame.from_array(np.full((480, 640), 1000, np.uint16), k, stamp=0.0)
    >>> depth_to_points(frame.metres(), k, decimation=80).shape
    (48, 3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from coego_nav.geometry import Intrinsics

Z16_SCALE = 0.001  # RealSense default depth unit: 1 mm


class DepthFrameError(ValueError):
    """A depth (or colour) array that cannot be used: wrong dtype, shape or values."""


@dataclass(frozen=True)
class DepthFrame:
    """One depth image with what is needed to interpret it.

    `data` is `uint16` (units of `depth_scale` m; 0 = no reading) or `float32` metres
    (0 or NaN = no reading). `stamp` is monotonic seconds at receipt; `frame_id` names the
    optical frame the depth is expressed in.
    """

    data: np.ndarray
    intrinsics: Intrinsics
    stamp: float
    frame_id: str = "robot_depth_optical"
    depth_scale: float = Z16_SCALE
    _metres: list = field(default_factory=list, repr=False, compare=False)

    @classmethod
    def from_array(cls, data, intrinsics: Intrinsics, stamp: float,
                   frame_id: str = "robot_depth_optical",
                   depth_scale: float = Z16_SCALE) -> DepthFrame:
        """Validate `data` and wrap it; raises `DepthFrameError` with a reason on bad input."""
        if not isinstance(data, np.ndarray):
            raise DepthFrameError(f"depth must be a numpy array, got {type(data).__name__}")
        if data.ndim == 3 and data.shape[2] == 1:
            data = data[:, :, 0]
        if data.ndim != 2:
            raise DepthFrameError(f"depth must be a 2-D image, got shape {data.shape}")
        if data.dtype == np.float64:
            data = data.astype(np.float32)
        if data.dtype not in (np.uint16, np.float32):
            raise DepthFrameError(f"depth dtype must be uint16 (z16) or float32 metres, "
                                  f"got {data.dtype}")
        if data.shape != (intrinsics.height, intrinsics.width):
            raise DepthFrameError(f"depth is {data.shape[1]}x{data.shape[0]} but intrinsics are "
                                  f"{intrinsics.width}x{intrinsics.height}")
        if not (isinstance(stamp, (int, float)) and math.isfinite(stamp)):
            raise DepthFrameError(f"stamp must be a finite number of seconds, got {stamp!r}")
        if not (math.isfinite(depth_scale) and depth_scale > 0):
            raise DepthFrameError(f"depth_scale must be positive, got {depth_scale}")
        if data.dtype == np.float32:
            # +-inf and negative depths are not readings; map them to NaN once, here.
            bad = ~np.isfinite(data) | (data < 0)
            if bad.any():
                data = np.where(bad, np.float32(np.nan), data)
            depth_scale = 1.0
        return cls(data, intrinsics, float(stamp), frame_id, float(depth_scale))

    @property
    def is_raw(self) -> bool:
        """True for integer sensor units, False for float metres."""
        return self.data.dtype == np.uint16

    def metres(self) -> np.ndarray:
        """Depth as float32 metres with NaN where there is no reading (computed once)."""
        if not self._metres:
            if self.is_raw:
                m = self.data.astype(np.float32) * np.float32(self.depth_scale)
                m[self.data == 0] = np.nan
            else:
                m = self.data
            self._metres.append(m)
        return self._metres[0]

    def metres_to_raw(self, metres):
        """Express a distance (scalar or array, metres) in this frame's units and dtype."""
        if self.is_raw:
            raw = np.clip(np.rint(np.asarray(metres, dtype=np.float64) / self.depth_scale),
                          0, 65535)
            return raw.astype(np.uint16)
        return np.asarray(metres, dtype=np.float32)


@dataclass(frozen=True)
class ColorFrame:
    """One RGB image (H x W x 3 uint8) with its monotonic receipt stamp."""

    rgb: np.ndarray
    stamp: float
    frame_id: str = "robot_color_optical"

    def __post_init__(self) -> None:
        rgb = self.rgb
        if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise DepthFrameError(f"colour must be an H x W x 3 array, got "
                                  f"{getattr(rgb, 'shape', type(rgb).__name__)}")
        if rgb.dtype != np.uint8:
            raise DepthFrameError(f"colour dtype must be uint8, got {rgb.dtype}")
        if not math.isfinite(self.stamp):
            raise DepthFrameError("colour stamp must be finite")


def pixel_rays(intrinsics: Intrinsics, decimation: int = 1) -> np.ndarray:
    """Optical-frame ray per (decimated) pixel, scaled so that z = 1: shape (h, w, 3)."""
    u = np.arange(0, intrinsics.width, decimation, dtype=np.float64)
    v = np.arange(0, intrinsics.height, decimation, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    x = (uu - intrinsics.cx) / intrinsics.fx
    y = (vv - intrinsics.cy) / intrinsics.fy
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def depth_to_points(depth: np.ndarray, intrinsics: Intrinsics, *, depth_scale: float = Z16_SCALE,
                    min_range: float = 0.0, max_range: float = math.inf, decimation: int = 1,
                    return_pixels: bool = False):
    """Back-project a depth image into N x 3 optical-frame points (metres).

    `depth` is uint16 in `depth_scale` units or float metres; 0, NaN and readings outside
    [min_range, max_range] are dropped. With `return_pixels`, also returns the (N, 2) integer
    (u, v) pixel of each point in the full-resolution image.
    """
    if decimation < 1:
        raise ValueError(f"decimation must be >= 1, got {decimation}")
    depth = np.asarray(depth)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise DepthFrameError(f"depth shape {depth.shape} does not match intrinsics "
                              f"{intrinsics.width}x{intrinsics.height}")
    sub = depth[::decimation, ::decimation]
    z = sub.astype(np.float64)
    if np.issubdtype(depth.dtype, np.integer):
        z *= depth_scale
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(z) & (z > 0) & (z >= min_range) & (z <= max_range)
    vs, us = np.nonzero(valid)
    zv = z[vs, us]
    u_full, v_full = us * decimation, vs * decimation
    x = (u_full - intrinsics.cx) / intrinsics.fx * zv
    y = (v_full - intrinsics.cy) / intrinsics.fy * zv
    points = np.stack([x, y, zv], axis=1)
    if return_pixels:
        return points, np.stack([u_full, v_full], axis=1)
    return points
