"""Fake record3d: an iPhone streaming a flat wall over "USB", callbacks on a worker thread.

Knobs: `DEVICES` (how many phones are plugged), `POSE` (the ARKit camera quaternion),
`STOP_AFTER` (frames until the stream stops, as when the app is closed).
"""

import threading
import time

import numpy as np

from _log import note

DEVICES = 1
POSE = (0.0, 0.0, 0.0, 1.0)  # qx, qy, qz, qw: upright, looking at the horizon
STOP_AFTER = None
RATE_HZ = 60.0


class DeviceInfo:
    def __init__(self, i):
        self.product_id, self.udid = 4776, f"fake-udid-{i}"


class IntrinsicMat:
    fx, fy, tx, ty = 700.0, 700.0, 359.5, 479.5  # for the 720x960 RGB image


class CameraPose:
    def __init__(self):
        self.qx, self.qy, self.qz, self.qw = POSE
        self.tx = self.ty = self.tz = 0.0


class Record3DStream:
    def __init__(self):
        self.on_new_frame = None
        self.on_stream_stopped = None
        self._thread = None

    @staticmethod
    def get_connected_devices():
        return [DeviceInfo(i) for i in range(DEVICES)]

    def connect(self, dev):
        note("record3d", "connect", dev.udid)
        self._thread = threading.Thread(target=self._stream, daemon=True)
        self._thread.start()
        return True

    def _stream(self):
        n = 0
        while True:
            time.sleep(1.0 / RATE_HZ)
            if STOP_AFTER is not None and n >= STOP_AFTER:
                self.on_stream_stopped()
                return
            n += 1
            self.on_new_frame()

    def get_depth_frame(self):
        return np.full((256, 192), 2.0, np.float32)

    def get_rgb_frame(self):
        return np.zeros((960, 720, 3), np.uint8)

    def get_intrinsic_mat(self):
        return IntrinsicMat()

    def get_camera_pose(self):
        return CameraPose()
