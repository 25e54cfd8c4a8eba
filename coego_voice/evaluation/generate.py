"""A labelled set from the simulator: one labelled solid in front of the camera per frame,
rendered in colour and depth, the ground truth taken from the render itself (the solid's
nearest visible point gives distance, side and height band).

Ground obstacles (cabinet, chair, box, pole) are seen from the robot's camera (0.4 m);
the ones that block only the person (lamp, branch) from chest height (1.3 m), where a camera
sees them. Sides cycle through left / ahead / right at about 30 degrees (the label keeps the side of
the nearest point, which for a wide solid may differ).

Example:
    >>> import tempfile
    >>> s = load_eval_set(make_eval_set(Path(tempfile.mkdtemp()) / "sim", seed=0, frames=3))
    >>> [(f.label.label, f.label.side) for f in s.frames]
    [('cabinet', 'left'), ('chair', 'left'), ('box', 'right')]
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from coego_nav.depth import pixel_rays
from coego_nav.geometry import CameraMount
from coego_nav.messages import height_band, side_of
from coego_nav.sim.render import K_D435_SIM, LABEL_ID, Renderer, SensorModel, camera_pose, colorize
from coego_nav.sim.scene import Box, Cylinder, Scene
from coego_voice.evaluation.dataset import load_eval_set  # noqa: F401 - the docstring example

# kind -> (synonyms, camera height, half depth of the solid along the view)
KINDS = {
    "cabinet": (("cupboard", "wardrobe", "closet", "shelf", "dresser"), 0.4, 0.25),
    "chair": (("seat", "stool", "armchair"), 0.4, 0.25),
    "box": (("carton", "package", "parcel", "crate"), 0.4, 0.2),
    "pole": (("post", "pillar", "column", "rod"), 0.4, 0.05),
    "lamp": (("light", "lampshade", "lantern", "chandelier"), 1.3, 0.22),
    "branch": (("bough", "limb", "tree", "twig"), 1.3, 0.04),
}
BEARING = {"left": 30.0, "ahead": 0.0, "right": -30.0}
USER_HEIGHT = 1.75


def _solid(kind: str, x: float, y: float, rng: np.random.Generator):
    if kind == "cabinet":
        return Box(kind, (x, y, 0.6), (0.5, 0.8, 1.2), yaw=rng.uniform(-0.2, 0.2), name=kind)
    if kind == "chair":
        return Box(kind, (x, y, 0.45), (0.5, 0.5, 0.9), yaw=rng.uniform(-0.4, 0.4), name=kind)
    if kind == "box":
        return Box(kind, (x, y, 0.2), (0.4, 0.45, 0.4), yaw=rng.uniform(-0.3, 0.3), name=kind)
    if kind == "pole":
        return Cylinder(kind, x, y, 0.05, 0.0, 2.2, name=kind)
    if kind == "lamp":
        bottom = rng.uniform(1.5, 1.6)
        return Cylinder(kind, x, y, 0.22, bottom, bottom + 0.3, name=kind)
    return Box(kind, (x, y, rng.uniform(1.45, 1.6)), (0.08, 1.2, 0.08), name=kind)  # branch


def _truth(depth: np.ndarray, labels: np.ndarray, kind: str, mount: CameraMount, k):
    """(distance, bearing, height) of the solid's nearest visible point, or None."""
    mask = (labels == LABEL_ID[kind]) & (depth > 0)
    if mask.sum() < 300:
        return None
    pts = pixel_rays(k)[mask] * depth[mask][:, None]
    t = mount.T_base_optical()
    base = pts @ t[:3, :3].T + t[:3, 3]
    ranges = np.hypot(base[:, 0], base[:, 1])
    near = base[np.argmin(ranges)]
    return float(ranges.min()), math.degrees(math.atan2(near[1], near[0])), float(near[2])


def make_eval_set(out: str | Path, seed: int = 0, frames: int = 24) -> Path:
    """Write a labelled set of `frames` frames to `out` (which must not exist yet)."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: exists and is not empty")
    for sub in ("depth", "color", "labels"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    k = K_D435_SIM
    kinds = list(KINDS)
    sides = list(BEARING)
    written = 0
    while written < frames:
        kind = kinds[written % len(kinds)]
        side = sides[(written + written // len(kinds)) % len(sides)]  # every kind, every side
        synonyms, cam_height, half = KINDS[kind]
        near = rng.uniform(0.65, 1.0)
        bearing = math.radians(BEARING[side] + rng.uniform(-3, 3))
        mount = CameraMount(height=cam_height)
        solid = _solid(kind, (near + half) * math.cos(bearing), (near + half) * math.sin(bearing),
                       rng)
        scene = Scene([solid], 2.6, (0.0, 0.0, 0.0), (6.0, 0.0), f"eval-{seed}-{written}", seed)
        clean, labels = Renderer(scene).render(k, camera_pose(0.0, 0.0, 0.0, mount), 7.0)
        depth = SensorModel(noise_k=0.002, dropout=0.005, seed=seed * 1000 + written).apply(clean)
        truth = _truth(depth, labels, kind, mount, k)
        if truth is None:  # the solid is out of view: draw again
            continue
        distance, bearing_deg, height = truth
        frame_id = f"{written:06d}"
        mm = np.clip(np.rint(np.nan_to_num(depth) * 1000), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(out / "depth" / f"{frame_id}.png"), mm)
        cv2.imwrite(str(out / "color" / f"{frame_id}.png"),
                    cv2.cvtColor(colorize(labels, clean), cv2.COLOR_RGB2BGR))
        (out / "labels" / f"{frame_id}.toml").write_text(
            f'label = "{kind}"\nsynonyms = {json.dumps(list(synonyms))}\n'
            f'side = "{side_of(bearing_deg)}"\nband = "{height_band(height, USER_HEIGHT)}"\n'
            f"distance_m = {distance:.3f}\n\n[camera]\nheight = {cam_height}\npitch_deg = 0.0\n")
        written += 1
    (out / "intrinsics.json").write_text(json.dumps(
        {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height}))
    (out / "set.toml").write_text(
        f'name = "sim-{seed}"\nseed = {seed}\nuser_height = {USER_HEIGHT}\n'
        f'description = "coego make-eval-set: one labelled solid per frame, flat colours"\n')
    return out
