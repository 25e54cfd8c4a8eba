"""`coego demo`: the main job on the embedded defaults, with no hardware, network or weights.

Today: the bundled real RealSense frames (a bedroom floor seen from 10 cm) replayed as stills
through the whole loop, narration written to WAV, a summary printed.

Example:
    coego demo --out /tmp/demo
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from coego_voice.config import ConfigError
from coego_voice.replay import (
    FolderReplaySource, ReplayError, SimClock, add_loop_arguments, build_loop, run_replay,
    summarize, write_events,
)

BUNDLED = Path(__file__).parent / "data" / "realsense_floor"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="coego demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_loop_arguments(parser, "coego_out/demo")
    parser.set_defaults(height=0.1, pitch=0.0)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    print(f"Co-Ego demo: replaying {BUNDLED.name} (real RealSense frames, camera "
          f"{args.height:.2f} m above the floor)")
    try:
        source = FolderReplaySource(BUNDLED)
        clock = SimClock()
        loop = build_loop(args, clock, args.out)
    except (ReplayError, ConfigError, ValueError) as exc:
        print(f"coego demo: {exc}", file=sys.stderr)
        return 2
    try:
        per_image = run_replay(source, loop, clock, stills=True)
    finally:
        loop.close()
    path = write_events(args.out, per_image)
    print(summarize(per_image, loop))
    print(f"events: {path}   audio: {args.out / 'audio'}")
    return 0
