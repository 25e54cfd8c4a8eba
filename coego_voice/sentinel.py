"""The geometric trigger: the nearest robust obstacle inside the ROI, with hysteresis,
debounce, floor rejection and a *blind* state.

Every geometric test the trigger makes (not floor, below the ceiling, inside the walking
corridor, nearer than the trigger distance) is, for a fixed camera mount, an upper bound on the
depth along each pixel's ray. Those bounds are folded once into one per-pixel limit image, so a
frame costs one `cv2.inRange` over the ROI plus a count; the cluster analysis runs only when
enough pixels are near. The ROI is sampled on a grid every `sample_step` pixels (4: 0.54 degrees
on a D435 at 848x480, 1.1 cm at 1.2 m), far finer than the smallest cluster that may trigger.

Example:
    >>> from coego_nav.geometry import Intrinsics, CameraMount
    >>> k = Intrinsics(600, 600, 319.5, 239.5, 640, 480)
    >>> s = Sentinel(SentinelConfig(), CameraMount(height=0.4))
    >>> depth = np.full((480, 640), 3000, np.uint16); depth[100:300, 250:400] = 800
    >>> s.measure(DepthFrame.from_array(depth, k, 0.0)).distance.__round__(2)
    0.8
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from coego_nav.depth import DepthFrame, pixel_rays
from coego_nav.geometry import CameraMount, Intrinsics
from coego_voice.config import SentinelConfig
from coego_voice.messages import (
    BlindEvent, ClearEvent, HazardEvent, SentinelEvent, SightRestoredEvent,
)


@dataclass(frozen=True)
class Reading:
    """One frame's measurement, before hysteresis and debounce."""

    stamp: float
    valid_fraction: float
    near_px: int  # grid samples inside all bounds
    distance: float | None = None  # horizontal range to the nearest robust cluster, m
    point_base: tuple[float, float, float] | None = None
    bearing_deg: float = 0.0
    height: float = 0.0
    cluster_px: int = 0
    pixel: tuple[int, int] = (0, 0)


@dataclass
class _RoiTables:
    """Per-(camera, mount, units) tables for the sampled ROI."""

    rows: slice
    cols: slice
    lower: np.ndarray  # per-pixel min range in frame units (cv2 wants both bounds as arrays)
    lower_scalar: float
    limit_trigger: np.ndarray  # per-pixel inclusive upper bound, frame units
    limit_release: np.ndarray
    range_per_unit: np.ndarray  # flat: horizontal range (m) per frame unit of depth, float32
    rays_base: np.ndarray  # flat (h*w, 3): base-frame direction per metre of optical depth
    origin: np.ndarray  # camera position in the base frame
    scale: float  # metres per frame unit
    width: int  # grid columns, to unflatten indices
    flat_index: np.ndarray  # (grid rows, grid cols) int32: each sample's flat index


def _depth_bounds(rays: np.ndarray, origin: np.ndarray, cfg: SentinelConfig,
                  distance: float) -> np.ndarray:
    """Largest optical depth (m) per ray that keeps the point off the floor, under the
    ceiling, inside the corridor and nearer than `distance` horizontally."""
    dx, dy, dz = rays[..., 0], rays[..., 1], rays[..., 2]
    h = origin[2]
    inf = np.inf
    horizontal = np.hypot(dx, dy)
    # the ground band widens with range: mount pitch error and floor slope, tan(ground_slope)
    down = horizontal * math.tan(math.radians(cfg.ground_slope_deg)) - dz
    with np.errstate(divide="ignore", invalid="ignore"):
        floor = np.where(down > 0, (h - cfg.ground_tolerance) / down, inf)
        ceiling = np.where(dz > 0, (cfg.max_height - h) / dz, inf)
        left = np.where(dy > 0, (cfg.corridor_half_width - origin[1]) / dy, inf)
        right = np.where(dy < 0, (cfg.corridor_half_width + origin[1]) / -dy, inf)
        near = np.where(horizontal > 0, distance / horizontal, inf)
    bound = np.minimum.reduce([floor, ceiling, left, right, near,
                               np.full_like(dx, cfg.max_range)])
    if h <= cfg.ground_tolerance:
        bound[:] = 0.0  # camera inside the ground band: nothing is off the floor
    return np.maximum(bound, 0.0)


def build_tables(intrinsics: Intrinsics, mount: CameraMount, cfg: SentinelConfig,
                 depth_scale: float, raw: bool) -> _RoiTables:
    """Precompute the ROI's per-pixel limits for one camera, mount and depth unit."""
    u0, v0, u1, v1 = cfg.roi
    c0, c1 = int(u0 * intrinsics.width), max(int(u0 * intrinsics.width) + 1,
                                               int(round(u1 * intrinsics.width)))
    r0, r1 = int(v0 * intrinsics.height), max(int(v0 * intrinsics.height) + 1,
                                                int(round(v1 * intrinsics.height)))
    step = cfg.sample_step
    rows, cols = slice(r0, r1, step), slice(c0, c1, step)
    rays_opt = pixel_rays(intrinsics)[rows, cols]
    t = mount.T_base_optical()
    rays_base = rays_opt @ t[:3, :3].T
    origin = t[:3, 3].copy()
    trig = _depth_bounds(rays_base, origin, cfg, cfg.trigger_distance)
    rel = _depth_bounds(rays_base, origin, cfg, cfg.trigger_distance + cfg.release_margin)
    scale = depth_scale if raw else 1.0

    def to_units(metres: np.ndarray) -> np.ndarray:
        if raw:  # inclusive upper bound in integer units; 0 stays excluded by `lower`
            return np.clip(np.floor(metres / scale - 1e-9), 0, 65535).astype(np.uint16)
        return metres.astype(np.float32)

    lower = max(1, math.ceil(cfg.min_range / scale)) if raw else max(cfg.min_range, 1e-6)
    limit_trigger = to_units(trig)
    lower_arr = np.full_like(limit_trigger, lower)
    return _RoiTables(rows, cols, lower_arr, lower, limit_trigger, to_units(rel),
                      (np.hypot(rays_base[..., 0], rays_base[..., 1]) * scale)
                      .astype(np.float32).reshape(-1),
                      rays_base.reshape(-1, 3), origin, scale, rays_base.shape[1],
                      np.arange(limit_trigger.size, dtype=np.int32).reshape(limit_trigger.shape))


_BRIDGE = np.ones((3, 3), np.uint8)


class Sentinel:
    """Stateful trigger: feeds frames through `measure`, applies debounce, hysteresis and the
    blind state, and emits `SentinelEvent`s."""

    def __init__(self, cfg: SentinelConfig, mount: CameraMount):
        self.cfg = cfg
        self.mount = mount
        self._tables: dict[tuple, _RoiTables] = {}
        self._hazard_id = 0
        self._active = False
        self._blind = False
        self._hits = self._misses = self._blind_count = self._sight_count = 0
        # minimum cluster size in grid samples (each stands for sample_step**2 pixels)
        self._px_per_sample = cfg.sample_step * cfg.sample_step
        self._min_px = max(1, math.ceil(cfg.min_cluster_px / self._px_per_sample))

    @property
    def active(self) -> bool:
        """True while a hazard is being reported."""
        return self._active

    @property
    def blind(self) -> bool:
        return self._blind

    def tables(self, frame: DepthFrame) -> _RoiTables:
        key = (frame.intrinsics, frame.depth_scale, frame.is_raw)
        tab = self._tables.get(key)
        if tab is None:
            tab = self._tables[key] = build_tables(frame.intrinsics, self.mount, self.cfg,
                                                   frame.depth_scale, frame.is_raw)
        return tab

    def measure(self, frame: DepthFrame, release: bool = False) -> Reading:
        """Valid fraction and nearest robust cluster for one frame (no state change).

        With `release`, the bound is the release distance (hysteresis while a hazard is on).
        """
        tab = self.tables(frame)
        roi = np.ascontiguousarray(frame.data[tab.rows, tab.cols])  # the sampling grid
        limit = tab.limit_release if release else tab.limit_trigger
        near = cv2.inRange(roi, tab.lower, limit)
        near_px = cv2.countNonZero(near)
        # valid: a reading at or beyond the sensor's minimum range; nearer ones (a hand or a
        # cloth over the lens reads 5-160 mm) are "too near or blocked", not a clear view
        valid = cv2.countNonZero(cv2.inRange(roi, tab.lower_scalar, 65535 if frame.is_raw
                                             else 1e9))
        valid_fraction = valid / max(1, roi.size)
        if near_px < self._min_px:
            return Reading(frame.stamp, valid_fraction, near_px)
        return self._nearest_cluster(frame, tab, roi, near, near_px, valid_fraction)

    def _nearest_cluster(self, frame, tab, roi, near, near_px, valid_fraction) -> Reading:
        # Label on a dilated mask so a one-sample hole (speckle dropout, IR stripe) does not
        # split an object, but size each cluster by its own near samples.
        count, labels = cv2.connectedComponents(cv2.dilate(near, _BRIDGE), connectivity=8,
                                                ltype=cv2.CV_16U)
        # flat indices of the near samples: a mask over a precomputed index grid (5 us on the
        # bench's 108 x 149 grid) beats findNonZero + arithmetic (10 us) and np.flatnonzero
        # (25 us); `take` on flat arrays beats 2-D fancy indexing several times over
        flat = tab.flat_index[near > 0]
        own = None  # each near sample's cluster, needed only where there are several
        if count == 2:  # one cluster, the common case: every near sample is in it
            sizes = np.array([0, len(flat)])
        else:
            own = labels.reshape(-1).take(flat)
            sizes = np.bincount(own, minlength=count)
            sizes[0] = 0
        big = sizes >= self._min_px
        if not big.any():
            return Reading(frame.stamp, valid_fraction, near_px)
        if own is not None and sizes[big].sum() < len(flat):  # drop the speckle's samples
            keep = big.take(own)
            flat, own = flat[keep], own[keep]
        ranges = roi.reshape(-1).take(flat) * tab.range_per_unit.take(flat)
        k = min(len(ranges) - 1, int(len(ranges) * self.cfg.percentile / 100.0))
        idx = int(np.argpartition(ranges, k)[k])
        cell = int(flat[idx])
        v, u = divmod(cell, tab.width)
        depth = float(roi[v, u]) * tab.scale
        point = tab.origin + tab.rays_base[cell] * depth
        full_v = tab.rows.start + v * tab.rows.step
        full_u = tab.cols.start + u * tab.cols.step
        cluster_px = int(sizes[1 if own is None else own[idx]]) * self._px_per_sample
        return Reading(frame.stamp, valid_fraction, near_px, float(ranges[idx]),
                       (float(point[0]), float(point[1]), float(point[2])),
                       math.degrees(math.atan2(point[1], point[0])), float(point[2]),
                       cluster_px, (int(full_u), int(full_v)))

    def process(self, frame: DepthFrame) -> tuple[Reading, list[SentinelEvent]]:
        """Measure one frame and update the state machine; returns the reading and events."""
        reading = self.measure(frame, release=self._active)
        events: list[SentinelEvent] = []
        cfg = self.cfg
        if reading.distance is not None:
            self._misses = 0
            self._hits += 1
            if not self._active and self._hits >= cfg.debounce_frames:
                self._active = True
                self._hazard_id += 1
                events.append(self._hazard(reading, onset=True))
            elif self._active:
                events.append(self._hazard(reading, onset=False))
        else:
            self._hits = 0
            if self._active:
                self._misses += 1
                if self._misses >= cfg.release_frames:
                    self._active = False
                    events.append(ClearEvent(reading.stamp, self._hazard_id,
                                             reading.valid_fraction))
        seeing = reading.valid_fraction >= cfg.min_valid_fraction or reading.distance is not None
        if not seeing:
            self._sight_count = 0
            self._blind_count += 1
            if not self._blind and self._blind_count >= cfg.blind_frames:
                self._blind = True
                events.append(BlindEvent(reading.stamp, reading.valid_fraction))
        else:
            self._blind_count = 0
            if self._blind:
                self._sight_count += 1
                if self._sight_count >= cfg.blind_frames:
                    self._blind = False
                    events.append(SightRestoredEvent(reading.stamp, reading.valid_fraction))
        return reading, events

    def reset(self, stamp: float) -> list[SentinelEvent]:
        """Forget the scene (a replayed still ends, the camera was swapped): clears an
        active hazard explicitly so downstream state follows."""
        events: list[SentinelEvent] = []
        if self._active:
            events.append(ClearEvent(stamp, self._hazard_id, 0.0))
        self._active = self._blind = False
        self._hits = self._misses = self._blind_count = self._sight_count = 0
        return events

    def _hazard(self, r: Reading, onset: bool) -> HazardEvent:
        return HazardEvent(r.stamp, self._hazard_id, onset, r.distance, r.point_base,
                           r.bearing_deg, r.height, r.valid_fraction, r.cluster_px, r.pixel)
