"""Depth sources by configured type, and the thread that keeps reading one.

The hardware back-ends (`realsense`, `record3d`) live in their own modules and import their
SDK there; this module holds the ones with no SDK: the simulator's cameras, depth frames from
a bus topic, and replays (a folder of PNGs, or an MCAP recording).

Example:
    >>> from coego_voice.daemon.config import SimCameraConfig
    >>> with make_source(SimCameraConfig(rate_hz=1000.0), "robot") as cam:
    ...     frame = cam.read()
    >>> frame.depth.data.dtype.name, frame.depth.frame_id
    ('uint16', 'robot_depth')
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

from coego_nav.bus import Bus, Topics
from coego_nav.depth import ColorFrame, DepthFrameError
from coego_nav.sources import DepthSource, SourceError, SourceFrame
from coego_nav.wire import Color, Decoder, Depth, frame_from_wire

log = logging.getLogger(__name__)


class SourceEnded(SourceError):
    """A recording played to its end: nothing to reconnect to."""


class _Paced:
    """Sleeps so that successive reads come at most `rate_hz` per second."""

    def __init__(self, rate_hz: float):
        self.period = 1.0 / rate_hz
        self._next = 0.0

    def wait(self) -> None:
        now = time.monotonic()
        if self._next > now:
            time.sleep(self._next - now)
        self._next = max(now, self._next) + self.period


class SimSource(DepthSource):
    """The simulator's mock camera at a fixed pose, paced; optionally "unplugged" after
    `stop_after_s` (every read then raises, as a dropped USB camera does)."""

    def __init__(self, cfg, role: str):
        from coego_nav.sim.camera import MockCamera, phone_camera_spec, robot_camera_spec
        from coego_nav.sim.scene import hallway, load_scene

        scene = hallway(cfg.seed) if cfg.scene == "hallway" else load_scene(cfg.scene)
        spec = (phone_camera_spec(cfg.height, seed=cfg.seed + 1) if role == "phone"
                else robot_camera_spec(cfg.height, seed=cfg.seed))
        pose = (cfg.x, cfg.y, math.radians(cfg.yaw_deg))
        self.cfg = cfg
        self.name = role
        self._camera = MockCamera(scene, spec, pose=lambda: pose, clock=time.monotonic)
        self._pace = _Paced(cfg.rate_hz)
        self._started: float | None = None

    def follow(self, pose: Callable[[], tuple]) -> None:
        """Ride on a moving body: `pose()` -> (x, y, yaw) in the scene."""
        self._camera.pose = pose

    @property
    def is_connected(self) -> bool:
        return self._camera.is_connected and not self._unplugged()

    def _unplugged(self) -> bool:
        return (self.cfg.stop_after_s > 0 and self._started is not None
                and time.monotonic() - self._started > self.cfg.stop_after_s)

    def connect(self) -> None:
        if self._unplugged():
            raise SourceError(f"{self.name}: simulated camera unplugged")
        self._camera.connect()
        if self._started is None:
            self._started = time.monotonic()

    def read(self) -> SourceFrame:
        self._pace.wait()
        if self._unplugged():
            raise SourceError(f"{self.name}: simulated camera unplugged")
        return self._camera.read()

    def close(self) -> None:
        self._camera.close()


class BusDepthSource(DepthSource):
    """Depth frames published on `<prefix>/depth/<camera>` in our schema (a phone app, or the
    dog node for the voice node), each with the colour image published just before it on
    `<prefix>/color/<camera>`, if any. Bad messages are counted by the decoder and skipped."""

    COLOR_PAIRING_S = 0.2

    def __init__(self, bus: Bus, topics: Topics, camera: str, decoder: Decoder,
                 timeout_s: float = 1.0):
        self.bus, self.topic, self.decoder = bus, topics.depth(camera), decoder
        self.color_topic = topics.color(camera)
        self.name = f"{camera} (bus)"
        self.timeout_s = timeout_s
        self._queue: queue.Queue = queue.Queue(maxsize=2)
        self._color: tuple[bytes, float] | None = None
        self._paired: tuple[bytes, ColorFrame] | None = None  # the last colour decoded
        self._subscribed = False
        self._connected = False
        self.bad_frames = 0

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if not self._subscribed:
            self.bus.subscribe(self.topic, self._on_depth)
            self.bus.subscribe(self.color_topic, self._on_color)
            self._subscribed = True
        self._connected = True

    def _on_color(self, topic: str, data: bytes) -> None:
        self._color = (data, time.monotonic())

    def _on_depth(self, topic: str, data: bytes) -> None:
        item = (data, time.monotonic(), self._color)
        try:
            self._queue.put_nowait(item)
        except queue.Full:  # the reader is behind: keep the newest
            try:
                self._queue.get_nowait()
            except queue.Empty:
                pass
            self._queue.put_nowait(item)

    def read(self) -> SourceFrame:
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                data, received, color = self._queue.get(
                    timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise SourceError(f"{self.name}: no depth on {self.topic} for "
                                  f"{self.timeout_s:.1f} s") from None
            msg = self.decoder.decode(data, received)
            if not isinstance(msg, Depth):
                continue
            try:
                frame = frame_from_wire(msg, received)
            except (DepthFrameError, ValueError) as exc:
                self.bad_frames += 1
                log.warning("%s: unusable depth message: %s", self.name, exc)
                continue
            return SourceFrame(frame, self._decode_color(color, received), msg.gravity)

    def _decode_color(self, color, received: float) -> ColorFrame | None:
        import cv2
        import numpy as np

        if color is None or received - color[1] > self.COLOR_PAIRING_S:
            return None
        if self._paired is not None and self._paired[0] is color[0]:
            return self._paired[1]  # a depth frame that overtook its colour: the last one again
        msg = self.decoder.decode(color[0], color[1])
        if not isinstance(msg, Color):
            return None
        bgr = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            self.bad_frames += 1
            return None
        frame = ColorFrame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), received, msg.frame_id)
        self._paired = (color[0], frame)
        return frame

    def close(self) -> None:
        self._connected = False


class PlaybackSource(DepthSource):
    """A recording played as a camera at `cfg.rate_hz`, from the start again if `cfg.loop`;
    subclasses say how to open it (`_open`) and what one item becomes (`_frame`)."""

    def __init__(self, cfg, role: str):
        self.cfg, self.name = cfg, role
        self._pace = _Paced(cfg.rate_hz)
        self._items = None

    def _open(self):
        raise NotImplementedError

    def _frame(self, item, now: float) -> SourceFrame:
        raise NotImplementedError

    @property
    def is_connected(self) -> bool:
        return self._items is not None

    def connect(self) -> None:
        self._items = iter(self._open())

    def read(self) -> SourceFrame:
        if self._items is None:
            raise SourceError(f"{self.name}: read() before connect()")
        self._pace.wait()
        item = next(self._items, None)
        if item is None and self.cfg.loop:
            self.connect()
            item = next(self._items, None)
        if item is None:
            raise SourceEnded(f"{self.name}: end of {self.cfg.path}")
        return self._frame(item, time.monotonic())

    def close(self) -> None:
        self._items = None


class FolderSource(PlaybackSource):
    """The voice core's replay folder as a camera: frames in name order."""

    def __init__(self, cfg, role: str):
        from coego_voice.replay import FolderReplaySource

        super().__init__(cfg, role)
        self._folder = FolderReplaySource(cfg.path)

    def _open(self):
        return self._folder

    def _frame(self, item, now: float) -> SourceFrame:
        from coego_nav.depth import DepthFrame

        if item.depth is None:
            raise SourceError(f"{self.name}: {item.error}")
        frame = DepthFrame.from_array(item.depth, self._folder.intrinsics, now,
                                      frame_id=f"{self.name}_depth")
        return SourceFrame(frame, None if item.color is None else ColorFrame(item.color, now))


def make_source(cfg, role: str, bus: Bus | None = None, topics: Topics | None = None,
                decoder: Decoder | None = None) -> DepthSource:
    """The configured camera for `role` ("robot" or "phone")."""
    if cfg.type == "sim":
        return SimSource(cfg, role)
    if cfg.type == "realsense":
        from coego_voice.daemon.realsense import RealSenseSource

        return RealSenseSource(cfg)
    if cfg.type == "record3d":
        from coego_voice.daemon.record3d_source import Record3DSource

        return Record3DSource(cfg)
    if cfg.type == "bus":
        if bus is None:
            raise SourceError("a bus camera needs a bus")
        return BusDepthSource(bus, topics or Topics(), cfg.camera, decoder or Decoder(),
                              cfg.timeout_s)
    if cfg.type == "replay":
        if Path(cfg.path).suffix == ".mcap":
            from coego_voice.daemon.recorder import McapSource

            return McapSource(cfg, role)
        return FolderSource(cfg, role)
    raise SourceError(f"unknown camera type {cfg.type!r}")


class SourceReader:
    """Keeps reading one source on its own thread, so a slow or hung camera never blocks
    the control loop: the loop takes the newest frame. A `SourceError` closes the source and
    reconnects after `reconnect_s` (a recording's end stops the reader)."""

    def __init__(self, source: DepthSource, reconnect_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic):
        self.source = source
        self.reconnect_s = reconnect_s
        self.clock = clock
        self.frames = 0
        self.dropped = 0  # frames replaced before the loop took them
        self.errors = 0
        self.last_error = ""
        self._latest: SourceFrame | None = None
        self._last_at: float | None = None
        self._times: deque[float] = deque(maxlen=30)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"read-{source.name}",
                                        daemon=True)

    @property
    def started(self) -> bool:
        return self._thread.is_alive() or self._stop.is_set()

    def start(self) -> SourceReader:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.source.close()
        except Exception as exc:
            log.warning("%s: close failed: %s", self.source.name, exc)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if not self.source.is_connected:
                    self.source.connect()
                frame = self.source.read()
            except SourceEnded as exc:
                self._failed(str(exc))
                return
            except Exception as exc:  # SourceError, an SDK's RuntimeError, a bad frame
                self._failed(f"{type(exc).__name__}: {exc}")
                try:
                    self.source.close()
                except Exception:
                    pass
                self._stop.wait(self.reconnect_s)
                continue
            now = self.clock()
            with self._lock:
                if self._latest is not None:
                    self.dropped += 1
                self._latest = frame
                self.frames += 1
                self._last_at = now
                self._times.append(now)

    def _failed(self, error: str) -> None:
        if self._stop.is_set():
            return  # shutting down: the publisher went first
        self.errors += 1
        if error != self.last_error:
            log.warning("%s: %s", self.source.name, error)
        self.last_error = error

    def take(self) -> SourceFrame | None:
        """The newest frame not taken yet, or None."""
        with self._lock:
            frame, self._latest = self._latest, None
        return frame

    def age(self, now: float | None = None) -> float:
        """Seconds since the last frame arrived (inf before the first)."""
        if self._last_at is None:
            return math.inf
        return (self.clock() if now is None else now) - self._last_at

    def stats(self) -> dict[str, float]:
        times = list(self._times)
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and \
            times[-1] > times[0] else 0.0
        age = self.age()
        return {"rate_hz": round(rate, 2), "age_s": round(age, 3) if math.isfinite(age) else -1,
                "frames": self.frames, "dropped": self.dropped, "errors": self.errors}
