#!/usr/bin/env python3
"""Export a local SmolVLM/Idefics3 transformers checkpoint to the ONNX parts Co-Ego's
onnxruntime back-end runs, and int8-quantize them.

Example:
    python scripts/export_onnx.py models/smolvlm-256m models/smolvlm-256m-onnx
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coego_voice.vlm.export import export_onnx  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", type=Path, help="folder with config.json + safetensors")
    parser.add_argument("out", type=Path, help="output folder (gets onnx/ and processor files)")
    parser.add_argument("--no-quantize", action="store_true", help="skip the int8 variants")
    parser.add_argument("--image-size", type=int, metavar="PX",
                        help="the vision encoder's square input (default: the model's own); "
                             "for SmolVLM a multiple of 64 up to 512. 384: 36 image tokens "
                             "instead of 64, the encoder about 2x faster; check its "
                             "descriptions (coego eval-prompts) first")
    args = parser.parse_args(argv)
    if not (args.checkpoint / "config.json").is_file():
        parser.error(f"{args.checkpoint}: no config.json, not a transformers checkpoint")
    try:
        export_onnx(args.checkpoint, args.out, quantize=not args.no_quantize,
                    image_size=args.image_size)
    except ValueError as exc:
        parser.error(str(exc))
    print(f"wrote {args.out}/onnx")
    return 0


if __name__ == "__main__":
    sys.exit(main())
