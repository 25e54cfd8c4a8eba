"""The describer interface and the geometric describer that needs no model."""

from __future__ import annotations

import numpy as np

from coego_voice.messages import HazardEvent
from coego_voice.phrasing import direction_words, distance_words


class DescriberError(RuntimeError):
    """A describer failed; the loop falls back to the geometric sentence."""


class Describer:
    """`describe(image, prompt, hazard, deadline) -> text`; `deadline` is monotonic seconds.

    Implementations should return early (with what they have) when the deadline passes.
    """

    name = "describer"
    is_model = False

    def describe(self, image: np.ndarray | None, prompt: str, hazard: HazardEvent,
                 deadline: float) -> str:
        raise NotImplementedError

    def close(self) -> None:
        """Free the model."""


class GeometricDescriber(Describer):
    """What the depth camera alone can say: no name, just where."""

    name = "geometric"

    def describe(self, image, prompt, hazard, deadline) -> str:
        return f"Obstacle, {distance_words(hazard.distance)} {direction_words(hazard.bearing_deg)}."


def to_pil(image: np.ndarray):
    """H x W x 3 uint8 RGB array -> PIL image (what HF processors take)."""
    from PIL import Image

    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3 \
            or image.dtype != np.uint8:
        raise DescriberError(f"image must be H x W x 3 uint8, got "
                             f"{getattr(image, 'shape', None)} {getattr(image, 'dtype', None)}")
    return Image.fromarray(image)


def chat_text(processor, prompt: str) -> str:
    """The model's chat template with one image and the prompt, ready for generation."""
    messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": prompt}]}]
    if getattr(processor, "chat_template", None):
        return processor.apply_chat_template(messages, add_generation_prompt=True)
    return f"User:<image>{prompt}<end_of_utterance>\nAssistant:"


def encoder_grid(config: dict) -> tuple[int, int, int]:
    """(the model's own image size, patch size, pixel-shuffle factor) of an Idefics3 / SmolVLM
    `config.json`, with SmolVLM's defaults."""
    vision = config.get("vision_config", {})
    return (int(vision.get("image_size", 512)), int(vision.get("patch_size", 16)),
            int(config.get("scale_factor", 4)))


def image_token_count(config: dict, size: int) -> int:
    """The image tokens a whole `size` px square becomes: its patches, pixel-shuffled."""
    _, patch, scale = encoder_grid(config)
    return (size // patch) ** 2 // scale ** 2


def small_image_budget(processor, longest_edge: int, image_tokens: int | None = None) -> None:
    """No image splitting and one patch of the encoder's size: SmolVLM then spends 64 image
    tokens instead of ~1,000 on a tiled 2048 px upscale. `image_tokens`: what an image of
    `longest_edge` px becomes, where that is not the model's own size (an ONNX encoder
    exported smaller)."""
    ip = processor.image_processor
    ip.do_image_splitting = False
    ip.size = {"longest_edge": longest_edge}
    ip.max_image_size = {"longest_edge": longest_edge}
    if image_tokens is not None:
        processor.image_seq_len = image_tokens


def processor_inputs(processor, image: np.ndarray | None, prompt: str, tensors: str):
    """Chat-templated prompt + image through the HF processor, for either back-end
    (`tensors` = "pt" or "np"); raises `DescriberError` when there is no usable image."""
    if image is None:
        raise DescriberError("no colour image")
    return processor(text=chat_text(processor, prompt), images=[to_pil(image)],
                     return_tensors=tensors)
