"""Soak run: the whole daemon (dog, human, voice on the in-process bus) over the mock
cameras for minutes, with a box that comes and goes in front of the robot. Reports resident
memory over time and whether every appearance of the box was triggered on.

This is a benchmark, not a test: it runs in real time.

Example:
    python scripts/soak.py --minutes 5 --json soak.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import threading
import time
from pathlib import Path

from coego_nav.bus import LocalBus
from coego_voice.daemon.app import build_nodes
from coego_voice.daemon.config import load_daemon_config
from coego_voice.daemon.health import rss_mb
from coego_voice.daemon.nodes import run

BOX_AT = 1.6  # the box's x; the robot stands 0.85 m before it, or 3 m before it
NEAR, FAR = BOX_AT - 0.85, BOX_AT - 3.0


def scene(folder: Path) -> Path:
    path = folder / "soak.json"
    path.write_text(json.dumps({"name": "soak", "start": [0.0, 0.0, 0.0], "goal": [6.0, 0.0],
                                "solids": [{"type": "box", "label": "box",
                                            "center": [BOX_AT, 0.0, 0.25],
                                            "size": [0.3, 0.5, 0.5]}]}))
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--period", type=float, default=8.0,
                        help="seconds between appearances of the box (half near, half far)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="coego-soak-"))
    cfg = load_daemon_config(None, {
        "robot_camera": {"type": "sim", "scene": str(scene(folder)), "rate_hz": 15.0},
        "phone_camera": {"type": "sim", "scene": str(scene(folder)), "rate_hz": 30.0,
                         "height": 1.3, "x": FAR},
        "voice": {"audio": {"sink": "null"}, "vlm": {"model": "geometric"}},
        "health": {"file": str(folder / "health-{node}.json")}})
    nodes = build_nodes(cfg, ("dog", "human", "voice"), LocalBus(), tts="fake", sink="null",
                        notice=lambda m: None)
    dog, _, voice = nodes
    t_start = time.monotonic()

    def pose():  # near the box for the first half of each period, far for the second
        phase = ((time.monotonic() - t_start) % args.period) / args.period
        return (NEAR if phase < 0.5 else FAR, 0.0, 0.0)

    dog.readers["robot"].source.follow(pose)
    stop = threading.Event()
    samples: list[tuple[float, float]] = []
    windows = {"near": 0, "triggered": 0}

    def sample():
        near_since = None
        while not stop.wait(0.1):
            now = time.monotonic()
            near = pose()[0] == NEAR
            if near and near_since is None:
                near_since = now
            elif not near and near_since is not None:  # a whole appearance has passed
                windows["near"] += 1
                windows["triggered"] += voice.last_hazard_at >= near_since
                near_since = None
            if not samples or now - t_start - samples[-1][0] >= 10.0:
                samples.append((now - t_start, rss_mb()))

    threading.Thread(target=sample, daemon=True).start()
    threading.Timer(args.minutes * 60, stop.set).start()
    try:
        run(nodes, cfg.rate_hz, stop)
    finally:
        for node in nodes:
            node.close()
    warm = [(t, m) for t, m in samples if t >= 60] or samples  # after the first minute
    span_min = (warm[-1][0] - warm[0][0]) / 60
    half = [(t, m) for t, m in samples if t >= samples[-1][0] / 2]  # the second half
    half_min = (half[-1][0] - half[0][0]) / 60
    loop = dog.timer.summary()
    figures = {"minutes": round((time.monotonic() - t_start) / 60, 2),
               "rss_at_1_min_mb": warm[0][1], "rss_at_end_mb": warm[-1][1],
               "rss_growth_after_1_min_mb_per_min": round((warm[-1][1] - warm[0][1]) / span_min,
                                                          3) if span_min > 0 else None,
               "rss_growth_second_half_mb_per_min": round((half[-1][1] - half[0][1]) /
                                                          half_min, 3) if half_min > 0 else None,
               "box_appearances": windows["near"], "appearances_triggered": windows["triggered"],
               "missed": windows["near"] - windows["triggered"], "hazard_onsets": voice.hazards,
               "spoken": voice.loop.counters["spoken"],
               "robot_frames": dog.readers["robot"].frames,
               "dog_loop_p99_ms": loop.get("p99_ms"), "watchdog_stops": dog.driver.watchdog_stops,
               "rss_samples_mb": [m for _, m in samples]}
    print(json.dumps(figures, indent=1))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1))
    return 0 if figures["missed"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
