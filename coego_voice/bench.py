"""`coego bench`: the latency figures that matter on the robot's CPU, against their targets.

- `sentinel_ms`: median time of the trigger on an 848x480 z16 frame with an obstacle at 1 m
  (the trigger path); `sentinel_clear_ms` the same on bare floor.
- `sentinel_vs_roi_copy`: `sentinel_ms` over the time to copy the ROI's bytes, same run.
- `urgent_audio_ms`: a new hazard's frame in -> its cached warning audio handed to the sink.
- `fresh_tts_ms`: a new 10-word sentence synthesized by pyttsx3/espeak-ng (median).

Example:
    coego bench --json
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np

from coego_nav.depth import DepthFrame
from coego_nav.geometry import CameraMount
from coego_nav.raycast import K_D435, render, to_z16

TARGETS = {"sentinel_ms": 0.3, "sentinel_vs_roi_copy": 4.0, "urgent_audio_ms": 30.0,
           "fresh_tts_ms": 100.0}


def bench_sentinel(repeat: int = 1000) -> dict:
    from coego_voice.config import SentinelConfig
    from coego_voice.sentinel import Sentinel

    mount = CameraMount(height=0.4, pitch=math.radians(10))
    near = DepthFrame.from_array(to_z16(render(K_D435, mount, [((1.0, -0.2, 0.0),
                                                               (1.4, 0.2, 0.8))])), K_D435, 0.0)
    floor = DepthFrame.from_array(to_z16(render(K_D435, mount)), K_D435, 0.0)
    sentinel = Sentinel(SentinelConfig(), mount)
    assert sentinel.measure(near).distance is not None  # the path measured is the trigger path
    tab = sentinel.tables(near)
    roi_full = near.data[tab.rows.start:tab.rows.stop, tab.cols]
    sentinel.measure(floor)
    # interleaved, so a busy moment of the machine weighs on the three figures alike
    trig_s, clear_s, copy_s = [], [], []
    for _ in range(repeat):
        for fn, out in ((lambda: sentinel.measure(near), trig_s),
                        (lambda: sentinel.measure(floor), clear_s),
                        (roi_full.copy, copy_s)):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
    trig, clear, copy = (statistics.median(t) * 1e3 for t in (trig_s, clear_s, copy_s))
    return {"sentinel_ms": trig, "sentinel_clear_ms": clear, "roi_copy_ms": copy,
            "sentinel_vs_roi_copy": trig / copy}


def bench_speech(tts_kind: str = "pyttsx3", repeat: int = 10) -> dict:
    from coego_voice.audio import NullSink
    from coego_voice.config import load_config
    from coego_voice.loop import VoiceLoop
    from coego_voice.tts import make_synthesizer
    from coego_voice.vlm.base import GeometricDescriber

    synth = make_synthesizer(tts_kind)
    config = load_config(None, {"narration": {"verbosity": "terse"}})
    mount = config.mount.to_mount()
    near = to_z16(render(K_D435, mount, [((0.45, -0.2, 0.0), (0.8, 0.2, 0.8))]))
    urgent = []
    for i in range(repeat):
        loop = VoiceLoop(config, GeometricDescriber(), synth, NullSink())
        for k in range(config.sentinel.debounce_frames):
            records = loop.step_array(near, K_D435, float(k))
        (speak,) = [r for r in records if r["event"] == "speak"]
        assert speak["cached"], "urgent cue was not served from the cache"
        urgent.append(speak["audio_ready_ms"])
    words = ("chair box door lamp branch table bag bike pole sign cart bench step wall "
             "plant barrier").split()
    fresh = []
    for i in range(repeat):
        sentence = " ".join(words[(i + j) % len(words)] for j in range(10))
        t0 = time.perf_counter()
        synth.synthesize(sentence)
        fresh.append((time.perf_counter() - t0) * 1e3)
    synth.close()
    return {"urgent_audio_ms": statistics.median(urgent), "fresh_tts_ms": statistics.median(fresh)}


UNITS = {"sentinel_vs_roi_copy": "x"}


def run(tts_kind: str = "pyttsx3") -> dict:
    figures = {**bench_sentinel(), **bench_speech(tts_kind)}
    out = {}
    for name, value in figures.items():
        entry = {"value": round(value, 4), "unit": UNITS.get(name, "ms")}
        if name in TARGETS:
            entry["target"] = TARGETS[name]
            entry["ok"] = value <= TARGETS[name]
        out[name] = entry
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="coego bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--tts", choices=["pyttsx3", "fake"], default="pyttsx3")
    args = parser.parse_args(argv)
    try:
        figures = run(args.tts)
    except Exception as exc:
        print(f"coego bench: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figures))
        return 0
    for name, f in figures.items():
        target = f" (target <= {f['target']}: {'ok' if f['ok'] else 'MISSED'})" if "target" in f \
            else ""
        print(f"{name:22s} {f['value']:10.4f} {f['unit']}{target}")
    return 0
