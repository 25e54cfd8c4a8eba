"""Export an Idefics3/SmolVLM transformers checkpoint to the three ONNX parts that
`OnnxDescriber` runs (the names of the published SmolVLM exports), and quantize them with
onnxruntime's dynamic int8 quantization.

Made for the robot's pipeline, where the processor never splits an image (one whole
`image_size` square, its patch mask all true):
- the vision encoder takes `pixel_values` only: patch i sits at position i and no attention
  mask is applied, which on SmolVLM-256M's encoder saved 4-10% of its time (the mask's
  broadcast add over 12 x 1024 x 1024 scores in each layer); `OnnxDescriber` refuses a
  partial mask for it, where the published export, which takes one, is fed it;
- `image_size` below the model's own (e.g. 384 of 512) encodes fewer patches, at the
  positions the model's bucketing gives a whole image of that size: 36 image tokens instead
  of 64, the encoder about 2x faster on SmolVLM-256M's size; what it does to the
  descriptions must be checked on real weights (`coego eval-prompts`) before a robot uses it;
- the decoder returns the logits of the last position only (greedy decoding reads nothing
  else), sparing the prefill a 49,280-wide output layer on every prompt token.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from coego_voice.registry import ONNX_PARTS, onnx_file
from coego_voice.vlm.base import encoder_grid, image_token_count, small_image_budget


def whole_image_positions(embeddings, side: int):
    """The position ids the encoder gives a whole image of `side` x `side` patches: its
    own bucketing of fractional patch coordinates onto its grid, the same float steps."""
    import torch

    grid = embeddings.num_patches_per_side
    boundaries = torch.arange(1 / grid, 1.0, 1 / grid)
    step = 1.0 / torch.tensor([side])
    coords = torch.clamp(torch.arange(side, dtype=torch.float32)[None, :] * step[:, None],
                         max=1.0 - 1e-6)
    bucket = torch.bucketize(coords, boundaries, right=True)[0]
    return (bucket[:, None] * grid + bucket[None, :]).reshape(-1)


def _modules(model, image_size: int):
    import torch
    from transformers import DynamicCache

    text_cfg = model.config.text_config
    layers = text_cfg.num_hidden_layers
    emb = model.model.vision_model.embeddings
    positions = whole_image_positions(emb, image_size // emb.patch_size)

    class Vision(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.m = model

        def forward(self, pixel_values):
            b, n, c, h, w = pixel_values.shape
            pv = pixel_values.reshape(b * n, c, h, w)
            vm = self.m.model.vision_model
            emb = vm.embeddings
            x = emb.patch_embedding(pv).flatten(2).transpose(1, 2)
            x = x + emb.position_embedding(positions)[None]  # a whole image's positions
            hidden = vm.encoder(inputs_embeds=x, attention_mask=None).last_hidden_state
            return self.m.model.connector(vm.post_layernorm(hidden))

    class Embed(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.e = model.get_input_embeddings()

        def forward(self, input_ids):
            return self.e(input_ids)

    class Decoder(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.m = model

        def forward(self, inputs_embeds, attention_mask, position_ids, *past):
            cache = DynamicCache()
            for i in range(layers):
                cache.update(past[2 * i], past[2 * i + 1], i)
            out = self.m.model.text_model(inputs_embeds=inputs_embeds,
                                          attention_mask=attention_mask,
                                          position_ids=position_ids, cache=cache, use_cache=True)
            logits = self.m.lm_head(out.last_hidden_state[:, -1:])
            presents = []
            for i in range(layers):
                presents += [cache.layers[i].keys, cache.layers[i].values]
            return (logits, *presents)

    return Vision(), Embed(), Decoder()


def _image_budget(checkpoint: Path, image_size: int | None) -> tuple[int, int]:
    """The encoder's square size and its image tokens, `image_size` checked against the
    checkpoint's config (a multiple of patch x pixel shuffle, up to the model's own)."""
    import json

    config = json.loads((checkpoint / "config.json").read_text())
    native, patch, scale = encoder_grid(config)
    size = native if image_size is None else image_size
    unit = patch * scale  # whole patches, then whole pixel-shuffle blocks
    if not (unit <= size <= native and size % unit == 0):
        raise ValueError(f"image_size must be a multiple of {unit} px, at most the model's "
                         f"own {native}, got {size}")
    return size, image_token_count(config, size)


def export_onnx(checkpoint: str | Path, out_dir: str | Path, quantize: bool = True,
                opset: int = 17, image_size: int | None = None) -> Path:
    """Write `out_dir/onnx/{part}.onnx` (+ `_int8` variants) and the processor files; the
    vision encoder takes `image_size` px squares (default: the model's own)."""
    import torch
    from transformers import AutoModelForImageTextToText, AutoProcessor

    checkpoint, out_dir = Path(checkpoint), Path(out_dir)
    size, tokens = _image_budget(checkpoint, image_size)  # before anything heavy is done
    (out_dir / "onnx").mkdir(parents=True, exist_ok=True)
    model = AutoModelForImageTextToText.from_pretrained(
        checkpoint, local_files_only=True, attn_implementation="eager").eval()
    processor = AutoProcessor.from_pretrained(checkpoint, local_files_only=True)
    if image_size is not None:  # the folder's processor says what its encoder takes
        small_image_budget(processor, size, tokens)
    processor.save_pretrained(out_dir)
    shutil.copy(checkpoint / "config.json", out_dir / "config.json")
    tcfg = model.config.text_config
    vision, embed, decoder = _modules(model, size)
    heads = tcfg.num_attention_heads
    kv, hd = getattr(tcfg, "num_key_value_heads", heads), tcfg.hidden_size // heads
    layers = tcfg.num_hidden_layers
    past_names = [f"past_key_values.{i}.{k}" for i in range(layers) for k in ("key", "value")]
    present_names = [f"present.{i}.{k}" for i in range(layers) for k in ("key", "value")]
    common = dict(dynamo=False, opset_version=opset)
    with torch.no_grad():
        torch.onnx.export(
            vision, (torch.rand(1, 1, 3, size, size),),
            str(onnx_file(out_dir, "vision_encoder", "fp32")),
            input_names=["pixel_values"], output_names=["image_features"],
            dynamic_axes={"pixel_values": {0: "batch", 1: "images"},
                          "image_features": {0: "images"}}, **common)
        torch.onnx.export(
            embed, (torch.tensor([[1, 2, 3]]),), str(onnx_file(out_dir, "embed_tokens", "fp32")),
            input_names=["input_ids"], output_names=["inputs_embeds"],
            dynamic_axes={"input_ids": {0: "batch", 1: "sequence"},
                          "inputs_embeds": {0: "batch", 1: "sequence"}}, **common)
        dynamic = {"inputs_embeds": {0: "batch", 1: "sequence"},
                   "attention_mask": {0: "batch", 1: "total"},
                   "position_ids": {0: "batch", 1: "sequence"},
                   "logits": {0: "batch"}}
        dynamic.update({n: {0: "batch", 2: "past"} for n in past_names})
        dynamic.update({n: {0: "batch", 2: "total"} for n in present_names})
        torch.onnx.export(
            decoder, (torch.rand(1, 3, tcfg.hidden_size), torch.ones(1, 5, dtype=torch.long),
                      torch.tensor([[2, 3, 4]]), *[torch.rand(1, kv, 2, hd) for _ in past_names]),
            str(onnx_file(out_dir, "decoder_model_merged", "fp32")),
            input_names=["inputs_embeds", "attention_mask", "position_ids", *past_names],
            output_names=["logits", *present_names], dynamic_axes=dynamic, **common)
    if quantize:
        quantize_int8(out_dir)
    return out_dir


def fuse_vision(fp32: Path, out: Path, heads: int, hidden: int) -> Path:
    """onnxruntime's transformer fusions on the vision encoder, FastGelu and LayerNormalization
    but not SkipLayerNormalization: onnxruntime 1.32's CPU SkipLayerNormalization took 55 ms
    for the encoder's 24, Add and LayerNormalization 19 (SmolVLM-256M, 512 px, 2 cores, int8
    encoder 376 -> 337 ms interleaved); its distance from the fp32 encoder's output is the
    same either way (0.038 relative, three random images)."""
    from onnxruntime.transformers.fusion_options import FusionOptions
    from onnxruntime.transformers.optimizer import optimize_model

    options = FusionOptions("vit")
    options.enable_skip_layer_norm = options.enable_bias_skip_layer_norm = False
    model = optimize_model(str(fp32), model_type="vit", num_heads=heads, hidden_size=hidden,
                           opt_level=1, optimization_options=options)
    model.save_model_to_file(str(out), use_external_data_format=False)
    return out


def quantize_int8(out_dir: str | Path) -> None:
    """Dynamic int8 weight quantization of each fp32 part -> `<part>_int8.onnx`. The vision
    encoder is fused first (`fuse_vision`) and only its MatMuls are quantized: its patch
    convolution as ConvInteger took 35 ms, in float 9 ms (SmolVLM-256M, 2 cores)."""
    import json
    import tempfile

    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    out_dir = Path(out_dir)
    vision = json.loads((out_dir / "config.json").read_text())["vision_config"]
    for part in ONNX_PARTS:
        source = onnx_file(out_dir, part, "fp32")
        only = None
        with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
            if part == "vision_encoder":
                source = fuse_vision(source, Path(tmp) / "fused.onnx",
                                     int(vision["num_attention_heads"]),
                                     int(vision["hidden_size"]))
                only = ["MatMul"]
            quantize_dynamic(str(source), str(onnx_file(out_dir, part, "int8")),
                             weight_type=QuantType.QInt8, op_types_to_quantize=only,
                             extra_options={"DefaultTensorType": onnx.TensorProto.FLOAT})
