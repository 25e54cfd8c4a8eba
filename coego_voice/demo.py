"""`coego demo`: the main job on the embedded defaults, with no hardware, network or weights.

Today: the bundled real RealSense frames (a bedroom floor seen from 10 cm) replayed as stills
through the whole loop, narration written to WAV, a summary printed.

Example:
    coego demo --out /tmp/demo
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from coego_voice.replay import add_loop_arguments, run_and_report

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
    return run_and_report("coego demo", args, BUNDLED, stills=True)
