"""The VLM on the clock (`coego bench --vlm`): each back-end on SmolVLM-256M's architecture
(`coego_voice.vlm.reference`, random weights), one 512 px image at 64 image tokens and the
`paper` prompt, through the describers the robot runs.

Per back-end (`onnx_int8`, the robot's, unsuffixed; `onnx_int8_384`, its encoder exported
for 384 px images, 36 image tokens, the image-size lever; `onnx_fp32`, `transformers_fp32`,
`transformers_int8` suffixed), medians over the runs after a warm-up:
- `vlm_vision_ms`: the vision encoder on the image;
- `vlm_ttft_ms`: vision and prefill to the first new token (preprocessing excluded);
- `vlm_decode_tok_s`: new tokens a second after the first;
- `vlm_describe_ms`: a whole `describe` (preprocessing included) of 12 new tokens, end of
  utterance suppressed so that every run has the same length.
`vlm_prompt_tokens` is the prompt's length (image tokens included) and `vlm_providers`
onnxruntime's execution providers on this machine (the CPU's is the one used).

Example:
    >>> _image().shape, NEW_TOKENS
    ((512, 512, 3), 12)
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from coego_voice.messages import HazardEvent

NEW_TOKENS = 12


def _image() -> np.ndarray:
    """A 512 x 512 RGB test card: a bright box on a grey floor (content does not change the
    compute; the size does)."""
    img = np.full((512, 512, 3), 110, np.uint8)
    img[180:420, 150:360] = (200, 160, 90)
    return img


def _hazard() -> HazardEvent:
    return HazardEvent(stamp=0.0, hazard_id=1, onset=True, distance=0.9,
                       point_base=(0.9, 0.16, 0.5), bearing_deg=10.0, height=0.5,
                       valid_fraction=0.9, cluster_px=2000, pixel=(255, 300))


def _runs(describer, prompt: str, repeat: int) -> list[tuple[float, dict]]:
    """`repeat` timed describes after one warm-up: (wall seconds, the describer's stats)."""
    image, hazard = _image(), _hazard()
    describer.describe(image, prompt, hazard, time.monotonic() + 600)
    out = []
    for _ in range(repeat):
        t0 = time.monotonic()
        describer.describe(image, prompt, hazard, time.monotonic() + 600)
        out.append((time.monotonic() - t0, dict(describer.last_stats)))
    return out


def onnx_figures(folder, variant: str, prompt: str, repeat: int, threads: int | None) -> dict:
    from coego_voice.vlm.onnx import OnnxDescriber

    d = OnnxDescriber(folder, variant, max_new_tokens=NEW_TOKENS, threads=threads)
    d.min_new_tokens = NEW_TOKENS
    runs = _runs(d, prompt, repeat)
    decode = [(s["new_tokens"] - 1) / (s["generate_s"] - s["first_token_s"]) for _, s in runs]
    return {"vlm_vision_ms": statistics.median([s["vision_s"] for _, s in runs]) * 1e3,
            "vlm_ttft_ms": statistics.median([s["first_token_s"] for _, s in runs]) * 1e3,
            "vlm_decode_tok_s": statistics.median(decode),
            "vlm_describe_ms": statistics.median([wall for wall, _ in runs]) * 1e3,
            "vlm_prompt_tokens": float(runs[0][1]["prompt_tokens"]),
            "new_tokens": float(runs[0][1]["new_tokens"])}


def transformers_figures(folder, int8: bool, prompt: str, repeat: int,
                         threads: int | None) -> dict:
    import torch

    from coego_voice.vlm.base import processor_inputs
    from coego_voice.vlm.hf import TransformersDescriber

    d = TransformersDescriber(folder, NEW_TOKENS, quantize_int8=int8, threads=threads)
    inputs = processor_inputs(d.processor, _image(), prompt, "pt")

    def vision() -> None:
        with torch.inference_mode():
            d.model.model.get_image_features(pixel_values=inputs["pixel_values"],
                                             pixel_attention_mask=inputs["pixel_attention_mask"])

    vision_ms = _timed_ms(vision, repeat)
    d.max_new_tokens = d.min_new_tokens = 1
    first = _runs(d, prompt, repeat)
    d.max_new_tokens = d.min_new_tokens = NEW_TOKENS
    whole = _runs(d, prompt, repeat)
    ttft = statistics.median([s["generate_s"] for _, s in first])
    generate = statistics.median([s["generate_s"] for _, s in whole])
    return {"vlm_vision_ms": vision_ms, "vlm_ttft_ms": ttft * 1e3,
            "vlm_decode_tok_s": (NEW_TOKENS - 1) / max(generate - ttft, 1e-9),
            "vlm_describe_ms": statistics.median([wall for wall, _ in whole]) * 1e3,
            "vlm_prompt_tokens": float(whole[0][1]["prompt_tokens"]),
            "new_tokens": float(whole[0][1]["new_tokens"])}


def _timed_ms(fn: Callable[[], None], repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.monotonic()
        fn()
        times.append(time.monotonic() - t0)
    return statistics.median(times) * 1e3


def providers() -> str:
    import onnxruntime as ort

    return ",".join(ort.get_available_providers())


def bench_vlm(repeat: int = 3, threads: int | None = None, backends=None) -> dict:
    """The figures of every back-end whose libraries are here, keyed as the module says."""
    from coego_voice.prompts import load_prompt
    from coego_voice.vlm.reference import SMALL_IMAGE, build_reference

    prompt = load_prompt("paper").text
    root = build_reference()
    hf, onnx = root / "hf", root / "onnx-model"
    small = root / f"onnx-model-{SMALL_IMAGE}"
    runs = {"onnx_int8": lambda: onnx_figures(onnx, "int8", prompt, repeat, threads),
            f"onnx_int8_{SMALL_IMAGE}": lambda: onnx_figures(small, "int8", prompt, repeat,
                                                             threads),
            "onnx_fp32": lambda: onnx_figures(onnx, "fp32", prompt, repeat, threads),
            "transformers_fp32": lambda: transformers_figures(hf, False, prompt, repeat, threads),
            "transformers_int8": lambda: transformers_figures(hf, True, prompt, repeat, threads)}
    out: dict = {"vlm_providers": providers()}
    for name in backends or runs:
        figures = runs[name]()
        if figures.pop("new_tokens") != NEW_TOKENS:
            raise RuntimeError(f"{name}: the describe did not give {NEW_TOKENS} tokens")
        suffix = "" if name == "onnx_int8" else f"_{name}"
        out.update({f"{key}{suffix}": value for key, value in figures.items()})
    return out


WARM_FRAMES = 15  # the first frames fill the costmap and load what the branch imports late


def _frame_to_command_ms(dog, frames, period_s: float, busy: Callable[[], bool]) -> list[float]:
    """The dog side's frame -> command time for each frame, frames paced at the camera's
    period; only frames after the warm-up and handled while `busy()` holds count."""
    out = []
    next_at = time.monotonic()
    for i, frame in enumerate(frames):
        next_at += period_s
        t0 = time.perf_counter()
        now = time.monotonic()
        dog.robot_frame(frame, now=now)
        dog.tick(now)
        if i >= WARM_FRAMES and busy():
            out.append((time.perf_counter() - t0) * 1e3)
        time.sleep(max(0.0, next_at - time.monotonic()))
    return out


def loop_during_vlm(frames: int = 150, root=None, variant: str = "int8",
                    threads: int | None = None, nice: int | None = None) -> dict:
    """`loop_p99_ms` and `loop_p99_during_vlm_ms`: the dog node's frame-to-command p99 (its
    `DogSide` on 848 x 480 frames at 15 Hz, a box in the repulsion's reach), alone, then
    while describes run back to back as the voice loop runs them in one process on the
    robot: on a worker thread, built and run `vlm.nice` below the loop (`nice`, default the
    config's)."""
    import math
    import threading

    from coego_nav.config import NavConfig
    from coego_nav.depth import DepthFrame
    from coego_nav.geometry import CameraMount
    from coego_nav.pair import DogSide
    from coego_nav.raycast import K_D435, render, to_z16
    from coego_voice.config import VLMConfig
    from coego_voice.prompts import load_prompt
    from coego_voice.vlm.onnx import OnnxDescriber
    from coego_voice.vlm.priority import lower_priority, run_lowered
    from coego_voice.vlm.reference import build_reference

    nice = VLMConfig().nice if nice is None else nice
    mount = CameraMount(height=0.4, pitch=math.radians(10))
    z = to_z16(render(K_D435, mount, [((0.9, 0.3, 0.0), (1.4, 0.8, 0.8))]))
    period = 1 / 15

    def run(busy) -> list[float]:
        dog = DogSide(NavConfig(), mount)
        return _frame_to_command_ms(
            dog, (DepthFrame.from_array(z, K_D435, i * period)
                  for i in range(frames + WARM_FRAMES)),
            period, busy)

    alone = run(lambda: True)
    folder = (root or build_reference()) / "onnx-model"
    describer = run_lowered(lambda: OnnxDescriber(folder, variant, max_new_tokens=NEW_TOKENS,
                                                  threads=threads), nice)
    describer.min_new_tokens = NEW_TOKENS
    prompt, image, hazard = load_prompt("paper").text, _image(), _hazard()
    stop, describing = threading.Event(), threading.Event()

    def describe_all() -> None:  # as the voice loop's worker: lowered, then describing
        lower_priority(nice)
        describer.describe(image, prompt, hazard, time.monotonic() + 600)  # warm
        while not stop.is_set():
            describing.set()
            describer.describe(image, prompt, hazard, time.monotonic() + 600)

    worker = threading.Thread(target=describe_all, name="coego-vlm", daemon=True)
    worker.start()
    describing.wait(120)
    try:
        during = run(describing.is_set)
    finally:
        stop.set()
        worker.join(timeout=30)
    return {"loop_p99_ms": float(np.percentile(alone, 99)),
            "loop_p99_during_vlm_ms": float(np.percentile(during, 99))}
