"""Fake pyrealsense2: a D435i that yields a flat wall, can be unplugged, and plays "bags".

Only the calls the product makes exist; their names and shapes follow pyrealsense2.
Test knobs: `DEVICE` (plugged, depth scale, the distance of the wall, frames until the USB
device drops), `BAG_FRAMES` (how many frames a bag file holds).
"""

import numpy as np

from _log import note


class _Enum:
    def __init__(self, *names):
        for n in names:
            setattr(self, n, n)


stream = _Enum("depth", "color")
format = _Enum("z16", "rgb8")
camera_info = _Enum("serial_number")


class _State:
    plugged = True
    depth_scale = 0.001
    wall_m = 1.2
    drop_after = None  # frames until wait_for_frames raises, as when the cable is pulled
    frames = 0


DEVICE = _State()
BAG_FRAMES = 3


class intrinsics:
    def __init__(self, w, h):
        self.width, self.height = w, h
        self.fx = self.fy = 0.8 * w
        self.ppx, self.ppy = (w - 1) / 2, (h - 1) / 2


class _Profile:
    def __init__(self, w, h):
        self._k = intrinsics(w, h)

    def as_video_stream_profile(self):
        return self

    def get_intrinsics(self):
        return self._k


class _Frame:
    def __init__(self, data, w, h):
        self._data, self.profile = data, _Profile(w, h)

    def get_data(self):
        return self._data

    def __bool__(self):
        return True


class _Frameset:
    def __init__(self, depth, color, aligned=False):
        self._depth, self._color, self.aligned = depth, color, aligned

    def get_depth_frame(self):
        return self._depth

    def get_color_frame(self):
        return self._color


class config:
    def __init__(self):
        self.streams, self.bag, self.serial = [], None, None

    def enable_stream(self, kind, w, h, fmt, fps):
        note("realsense", "enable_stream", kind, w, h, fmt, fps)
        self.streams.append((kind, w, h, fmt, fps))

    def enable_device(self, serial):
        self.serial = serial

    def enable_device_from_file(self, path, repeat_playback=True):
        note("realsense", "enable_device_from_file", path, repeat_playback)
        self.bag = path


class _Playback:
    def set_real_time(self, real_time):
        note("realsense", "set_real_time", real_time)


class _Sensor:
    def get_depth_scale(self):
        return DEVICE.depth_scale


class _Device:
    def first_depth_sensor(self):
        return _Sensor()

    def get_info(self, what):
        return "FAKE0001"

    def as_playback(self):
        return _Playback()


class _PipelineProfile:
    def get_device(self):
        return _Device()


class pipeline:
    def __init__(self):
        self._cfg = None
        self._sent = 0

    def start(self, cfg):
        if cfg.bag is None and not DEVICE.plugged:
            raise RuntimeError("No device connected")
        note("realsense", "start")
        self._cfg, self._sent = cfg, 0
        return _PipelineProfile()

    def wait_for_frames(self, timeout_ms=5000):
        if self._cfg.bag is not None:
            if self._sent >= BAG_FRAMES:
                raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
        else:
            if DEVICE.drop_after is not None and DEVICE.frames >= DEVICE.drop_after:
                DEVICE.plugged = False
            if not DEVICE.plugged:
                raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
        self._sent += 1
        DEVICE.frames += 1
        w, h = 848, 480
        if self._cfg.streams:
            w, h = self._cfg.streams[0][1], self._cfg.streams[0][2]
        raw = np.full((h, w), round(DEVICE.wall_m / DEVICE.depth_scale), np.uint16)
        color = np.zeros((h, w, 3), np.uint8)
        return _Frameset(_Frame(raw, w, h), _Frame(color, w, h))

    def stop(self):
        note("realsense", "stop")


class align:
    def __init__(self, to):
        note("realsense", "align", to)

    def process(self, frames):
        return _Frameset(frames.get_depth_frame(), frames.get_color_frame(), aligned=True)
