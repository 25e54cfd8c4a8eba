"""The camera boundary: every depth source (RealSense, the phone over Record3D, a recording, the
simulator's mock cameras) yields the same `SourceFrame`, normalized at ingest.

Follows lerobot's camera abstraction: `connect / read / close`, `is_connected`, usable as a
context manager; the SDK is imported inside each back-end's module only.

Example:
    >>> from coego_nav.sim.scene import hallway
    >>> from coego_nav.sim.camera import MockCamera, robot_camera_spec
    >>> cam = MockCamera(hallway(0), robot_camera_spec(), pose=lambda: (0.6, 0.0, 0.0))
    >>> with cam:
    ...     frame = cam.read()
    >>> frame.depth.data.shape, frame.color.rgb.shape
    ((240, 424), (240, 424, 3))
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from coego_nav.depth import ColorFrame, DepthFrame


class SourceError(RuntimeError):
    """A source that cannot connect or deliver (unplugged, no permission, timed out)."""


@dataclass(frozen=True)
class SourceFrame:
    """One capture: depth (always), colour matched to it (if the source has one), and the
    gravity vector in the depth camera's optical frame (phones; None for fixed mounts)."""

    depth: DepthFrame
    color: ColorFrame | None = None
    gravity: tuple[float, float, float] | None = None


class DepthSource(ABC):
    """A depth camera. `read()` blocks until the next frame (or raises `SourceError`)."""

    name: str = "depth"

    @property
    @abstractmethod
    def is_connected(self) -> bool: ...

    @abstractmethod
    def connect(self) -> None: ...

    @abstractmethod
    def read(self) -> SourceFrame: ...

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> DepthSource:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
