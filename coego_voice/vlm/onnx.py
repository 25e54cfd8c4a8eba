"""onnxruntime back-end for the ONNX exports published for SmolVLM (and made by
`coego_voice.vlm.export`): vision encoder, token embedding and a merged decoder with KV cache.

The loop: embed `input_ids`; on the first step only, run the vision encoder on `pixel_values`
(and the boolean `pixel_attention_mask`, where the export takes one) and write its rows where
`input_ids == image_token_id`;
the decoder takes `inputs_embeds`, `attention_mask`, `position_ids` and
`past_key_values.{i}.key|value` (starting empty, `[B, kv_heads, 0, head_dim]`) and returns
`logits` and `present.{i}.key|value`. Greedy, stopping at end of utterance or the deadline.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from coego_voice.registry import onnx_file
from coego_voice.vlm.base import (
    Describer, DescriberError, encoder_grid, image_token_count, processor_inputs,
    small_image_budget,
)


class OnnxDescriber(Describer):
    """Runs the three ONNX parts with onnxruntime on the CPU."""

    is_model = True

    def __init__(self, folder: str | Path, variant: str = "int8", max_new_tokens: int = 24,
                 threads: int | None = None):
        import onnxruntime as ort
        from transformers import AutoProcessor

        folder = Path(folder)
        self.name = f"onnx:{folder.name}:{variant}"
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = threads

        def session(part: str):
            path = onnx_file(folder, part, variant)
            if not path.is_file():
                raise DescriberError(f"missing ONNX file {path}")
            return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])

        self.vision, self.embed, self.decoder = (session(p) for p in
                                                 ("vision_encoder", "embed_tokens",
                                                  "decoder_model_merged"))
        self.vision_takes_mask = "pixel_attention_mask" in {
            i.name for i in self.vision.get_inputs()}  # the published export's; ours: none
        config = json.loads((folder / "config.json").read_text())
        text = config.get("text_config", config)
        self.image_token_id = int(config.get("image_token_id", config.get("image_token_index", -1)))
        heads = int(text["num_attention_heads"])
        self.kv_heads = int(text.get("num_key_value_heads", heads))
        self.head_dim = int(text.get("head_dim") or text["hidden_size"] // heads)
        self.past_names = [i.name for i in self.decoder.get_inputs()
                           if i.name.startswith("past_key_values.")]
        self.processor = AutoProcessor.from_pretrained(folder, local_files_only=True)
        native = encoder_grid(config)[0]
        side = self.vision.get_inputs()[0].shape[-1]  # ours: fixed at export; published: 512
        image_size = side if isinstance(side, int) else native
        small_image_budget(self.processor, image_size, image_token_count(config, image_size)
                           if image_size != native else None)
        self.image_size = image_size
        eos = {self.processor.tokenizer.eos_token_id,
               self.processor.tokenizer.convert_tokens_to_ids("<end_of_utterance>")}
        self.eos_ids = {e for e in eos if isinstance(e, int) and e >= 0}
        self.max_new_tokens = max_new_tokens
        self.min_new_tokens = 0  # end of utterance is ignored before this many (the bench: all)
        self.last_stats: dict = {}

    def _vision_feeds(self, inputs) -> dict:
        """The encoder's inputs; one exported for whole images only (no mask input) is
        refused a partial patch mask rather than given wrong positions."""
        mask = inputs["pixel_attention_mask"].astype(bool)
        feeds = {"pixel_values": inputs["pixel_values"].astype(np.float32)}
        if self.vision_takes_mask:
            feeds["pixel_attention_mask"] = mask
        elif not mask.all():
            raise DescriberError("this vision encoder was exported for whole images, but the "
                                 "processor padded this one (image splitting on?)")
        return feeds

    def describe(self, image, prompt, hazard, deadline) -> str:
        t0 = time.monotonic()
        inputs = processor_inputs(self.processor, image, prompt, "np")
        t1 = time.monotonic()
        ids = inputs["input_ids"].astype(np.int64)
        mask = inputs["attention_mask"].astype(np.int64)
        embeds = self.embed.run(None, {"input_ids": ids})[0]
        features = self.vision.run(None, self._vision_feeds(inputs))[0]
        t_vision = time.monotonic()
        slots = ids == self.image_token_id
        features = features.reshape(-1, embeds.shape[-1])
        if int(slots.sum()) != features.shape[0]:
            raise DescriberError(f"{int(slots.sum())} image tokens in the prompt but the encoder "
                                 f"gave {features.shape[0]} rows")
        embeds[slots] = features
        batch = ids.shape[0]
        past = {n: np.zeros((batch, self.kv_heads, 0, self.head_dim), np.float32)
                for n in self.past_names}
        position = np.cumsum(mask, axis=-1) - 1
        generated: list[int] = []
        t_first = math.nan
        for _ in range(self.max_new_tokens):
            outputs = self.decoder.run(None, {"inputs_embeds": embeds, "attention_mask": mask,
                                              "position_ids": position, **past})
            logits = outputs[0][0, -1]
            if len(generated) < self.min_new_tokens:
                logits[list(self.eos_ids)] = -np.inf
            token = int(logits.argmax())
            if not generated:
                t_first = time.monotonic()
            if token in self.eos_ids:
                break
            generated.append(token)
            if time.monotonic() > deadline:
                break
            for name, value in zip(self.past_names, outputs[1:]):
                past[name] = value
            embeds = self.embed.run(None, {"input_ids": np.array([[token]], np.int64)})[0]
            mask = np.concatenate([mask, np.ones((batch, 1), np.int64)], axis=1)
            position = position[:, -1:] + 1
        self.last_stats = {"preprocess_s": t1 - t0, "generate_s": time.monotonic() - t1,
                           "vision_s": t_vision - t1, "first_token_s": t_first - t1,
                           "prompt_tokens": int(ids.shape[1]), "new_tokens": len(generated)}
        return self.processor.tokenizer.decode(generated, skip_special_tokens=True).strip()
