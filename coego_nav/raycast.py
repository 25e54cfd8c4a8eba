"""A minimal exact ray caster for synthetic depth: a floor and axis-aligned boxes seen from a
camera mount. Used by the tests and `coego bench`; the simulator grows it into full scenes.

Example:
    >>> depth = render(K_D435, CameraMount(height=0.4), [((1.0, -0.2, 0.0), (1.4, 0.2, 0.8))])
    >>> round(float(depth[240, 424]), 2)
    1.0
"""

from __future__ import annotations

import numpy as np

from coego_nav.depth import pixel_rays
from coego_nav.geometry import CameraMount, Intrinsics

#: A D435i-like depth camera at 848x480 (about 90 x 60 degrees).
K_D435 = Intrinsics(424.0, 424.0, 423.5, 239.5, 848, 480)


def render(k: Intrinsics, mount: CameraMount, boxes=(), floor: bool = True,
           max_range: float = 8.0) -> np.ndarray:
    """Optical z-depth (float32 m, 0 = nothing within `max_range`) of floor and boxes.

    Each box is ((xmin, ymin, zmin), (xmax, ymax, zmax)) in the base frame.
    """
    t = mount.T_base_optical()
    rays_opt = pixel_rays(k)
    d = rays_opt @ t[:3, :3].T  # base-frame direction per unit optical depth
    o = t[:3, 3]
    best = np.full(d.shape[:2], np.inf)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(d[..., 2] < 0, -o[2] / d[..., 2], np.inf)
        best = np.minimum(best, s)
    for lo, hi in boxes:
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - o) / d
            t2 = (hi - o) / d
        tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
        hit = (tmax >= tmin) & (tmax > 0)
        best = np.where(hit, np.minimum(best, np.maximum(tmin, 0)), best)
    best[best > max_range] = 0.0
    return best.astype(np.float32)


def to_z16(depth_m: np.ndarray) -> np.ndarray:
    """float metres -> uint16 millimetres, 0 kept as 'no reading'."""
    return np.clip(np.rint(depth_m * 1000.0), 0, 65535).astype(np.uint16)
