"""VLM back-ends on a tiny random SmolVLM built here: the real loading code, real files."""

import time
import warnings

import numpy as np
import pytest

from coego_voice.messages import HazardEvent
from coego_voice.registry import (
    ManifestError, find_weights, get_spec, load_manifest, needed_files, weights_present,
)
from coego_voice.vlm import GeometricDescriber, make_describer
from coego_voice.vlm.base import DescriberError
from tiny_models import IMAGE_TOKENS, hub_layout

pytest.importorskip("torch")
pytest.importorskip("transformers")

HAZARD = HazardEvent(0.0, 1, True, 0.9, (0.9, 0.1, 0.3), 6.0, 0.3, 0.9, 900, (320, 240))
IMAGE = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
PROMPT = "An obstacle is very close. Briefly describe what it is and its relative position."


@pytest.fixture(scope="module")
def tiny(tiny_smolvlm):
    return tiny_smolvlm


@pytest.fixture(scope="module")
def tiny_onnx(tiny, tmp_path_factory):
    from coego_voice.vlm.export import export_onnx

    out = tmp_path_factory.mktemp("onnx") / "tiny-onnx"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        export_onnx(tiny, out, quantize=True)
    return out


def test_transformers_backend_generates_within_token_budget(tiny):
    from coego_voice.vlm.hf import TransformersDescriber

    d = TransformersDescriber(tiny, max_new_tokens=6)
    text = d.describe(IMAGE, PROMPT, HAZARD, time.monotonic() + 30)
    assert isinstance(text, str)
    assert 1 <= d.last_stats["new_tokens"] <= 6
    ids = d.processor(text="User:<image>x", images=[IMAGE], return_tensors="pt")["input_ids"]
    assert int((ids == d.model.config.image_token_id).sum()) == IMAGE_TOKENS  # no splitting
    with pytest.raises(DescriberError, match="deadline"):
        d.describe(IMAGE, PROMPT, HAZARD, time.monotonic() - 1)
    with pytest.raises(DescriberError, match="colour"):
        d.describe(None, PROMPT, HAZARD, time.monotonic() + 30)


def test_transformers_backend_dynamic_int8(tiny):
    from coego_voice.vlm.hf import TransformersDescriber

    d = TransformersDescriber(tiny, max_new_tokens=4, quantize_int8=True)
    assert "quantized.dynamic" in type(d.model.lm_head).__module__
    assert isinstance(d.describe(IMAGE, PROMPT, HAZARD, time.monotonic() + 30), str)


def test_onnx_export_matches_transformers_greedy_and_int8_runs(tiny, tiny_onnx):
    from coego_voice.vlm.hf import TransformersDescriber
    from coego_voice.vlm.onnx import OnnxDescriber

    ref = TransformersDescriber(tiny, max_new_tokens=8)
    fp32 = OnnxDescriber(tiny_onnx, variant="fp32", max_new_tokens=8)
    expected = ref.describe(IMAGE, PROMPT, HAZARD, time.monotonic() + 30)
    assert fp32.describe(IMAGE, PROMPT, HAZARD, time.monotonic() + 30) == expected
    assert fp32.last_stats["new_tokens"] == ref.last_stats["new_tokens"]
    int8 = OnnxDescriber(tiny_onnx, variant="int8", max_new_tokens=8)
    assert (tiny_onnx / "onnx" / "decoder_model_merged_int8.onnx").stat().st_size < \
        (tiny_onnx / "onnx" / "decoder_model_merged.onnx").stat().st_size
    assert isinstance(int8.describe(IMAGE, PROMPT, HAZARD, time.monotonic() + 30), str)
    # a deadline already passed still returns (at most one token), never hangs
    int8.describe(IMAGE, PROMPT, HAZARD, time.monotonic() - 1)
    assert int8.last_stats["new_tokens"] <= 1


def test_registry_finds_weights_via_env_and_falls_back_with_one_line(tiny_onnx, tmp_path,
                                                                     monkeypatch):
    spec = get_spec("smolvlm-256m-onnx")
    monkeypatch.setenv("COEGO_MODELS_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hub"))
    lines = []
    d = make_describer("smolvlm-256m-onnx", notice=lines.append)
    assert isinstance(d, GeometricDescriber)
    assert len(lines) == 1 and "smolvlm-256m-onnx" in lines[0] and "geometric" in lines[0]
    assert str(tmp_path / "empty") in lines[0]
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "smolvlm-256m-onnx").symlink_to(tiny_onnx)
    monkeypatch.setenv("COEGO_MODELS_DIR", str(tmp_path / "models"))
    assert find_weights(spec) == tmp_path / "models" / "smolvlm-256m-onnx"
    d = make_describer("smolvlm-256m-onnx", notice=lines.append)
    assert d.is_model and d.name.startswith("onnx:")


@pytest.mark.parametrize("model", ["smolvlm-256m-onnx", "smolvlm-256m"])
def test_the_files_the_registry_names_are_all_the_loaders_need(model, tiny, tiny_onnx, tmp_path):
    """A folder holding exactly `needed_files` (what `coego models list`'s command fetches), in
    the Hub's layout, loads and answers as the transformers 5 folder it was made from."""
    spec = get_spec(model)
    source = tiny_onnx if spec.backend == "onnx" else tiny
    full = hub_layout(tiny, source, tmp_path / "full")
    folder = tmp_path / model
    for name in needed_files(spec):
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes((full / name).read_bytes())
    assert weights_present(spec, folder) and weights_present(spec, source)
    hub, saved = (make_describer(model, str(f), max_new_tokens=6, notice=pytest.fail)
                  for f in (folder, source))
    assert hub.is_model and type(hub) is type(saved)
    assert hub.processor.tokenizer.eos_token_id == saved.processor.tokenizer.eos_token_id
    assert hub.processor.chat_template == saved.processor.chat_template
    deadline = time.monotonic() + 30
    assert hub.describe(IMAGE, PROMPT, HAZARD, deadline) == \
        saved.describe(IMAGE, PROMPT, HAZARD, deadline)


def test_broken_manifest_names_file_and_field(tmp_path):
    bad = tmp_path / "manifest.toml"
    bad.write_text('[[model]]\nid = "x"\nbackend = "tensorflow"\nvariant = "fp32"\n')
    with pytest.raises(ManifestError, match=r"manifest.toml: model\[0\].backend"):
        load_manifest(bad)
    bad.write_text("not toml [")
    with pytest.raises(ManifestError, match="not valid TOML"):
        load_manifest(bad)
    with pytest.raises(ManifestError, match="unknown model"):
        get_spec("gpt-17")


def assert_features_match(onnx, ref, inputs) -> int:
    """The ONNX encoder's image features against transformers' `get_image_features` on the
    same processor inputs; returns how many image tokens they are."""
    import torch

    got = onnx.vision.run(None, onnx._vision_feeds(inputs))[0]
    with torch.inference_mode():
        want = ref.model.model.get_image_features(
            pixel_values=torch.from_numpy(inputs["pixel_values"]),
            pixel_attention_mask=torch.from_numpy(inputs["pixel_attention_mask"]))
    want = getattr(want, "pooler_output", want)
    want = torch.cat(list(want)) if isinstance(want, (list, tuple)) else want
    got = got.reshape(-1, got.shape[-1])
    np.testing.assert_allclose(got, want.reshape(got.shape).numpy(), rtol=1e-3, atol=1e-4)
    return got.shape[0]


def test_the_exported_encoder_is_the_models_on_a_whole_image_and_refuses_a_padded_one(
        tiny, tiny_onnx):
    """Ours has no mask input (patch i at position i, no attention mask): equal to
    `get_image_features` on the processor's whole image, and a padded one is refused."""
    from coego_voice.vlm.base import processor_inputs
    from coego_voice.vlm.hf import TransformersDescriber
    from coego_voice.vlm.onnx import OnnxDescriber

    ref = TransformersDescriber(tiny, max_new_tokens=2)
    onnx = OnnxDescriber(tiny_onnx, variant="fp32", max_new_tokens=2)
    assert not onnx.vision_takes_mask
    inputs = processor_inputs(onnx.processor, IMAGE, PROMPT, "np")
    assert inputs["pixel_attention_mask"].all()  # unsplit: always a whole image
    assert_features_match(onnx, ref, inputs)
    padded = dict(inputs, pixel_attention_mask=inputs["pixel_attention_mask"].copy())
    padded["pixel_attention_mask"][..., -8:, :] = False
    with pytest.raises(DescriberError, match="whole images"):
        onnx._vision_feeds(padded)
    onnx.vision_takes_mask = True  # as the published export: the mask is fed, padded or not
    fed = onnx._vision_feeds(padded)
    assert fed["pixel_attention_mask"].dtype == bool and not fed["pixel_attention_mask"].all()


def test_the_int8_encoder_is_fused_without_skip_layer_norm(tiny_onnx):
    """FastGelu and LayerNormalization fused, residual adds left as Add (onnxruntime's CPU
    SkipLayerNormalization is the slower of the two), the patch convolution in float."""
    import collections
    import json

    import onnx

    from coego_voice.registry import onnx_file

    layers = json.loads((tiny_onnx / "config.json").read_text())["vision_config"][
        "num_hidden_layers"]
    ops = collections.Counter(n.op_type for n in
                              onnx.load(str(onnx_file(tiny_onnx, "vision_encoder", "int8"))).graph.node)
    assert ops["FastGelu"] == layers  # one per MLP
    assert ops["LayerNormalization"] == 2 * layers + 1  # two per layer and the last one's
    assert ops["SkipLayerNormalization"] == 0 and ops["Conv"] == 1
    assert ops["MatMulInteger"] + ops["DynamicQuantizeMatMul"] > 0  # its weights are int8


def test_the_exported_decoder_returns_the_last_positions_logits_only(tiny_onnx):
    from coego_voice.vlm.onnx import OnnxDescriber

    d = OnnxDescriber(tiny_onnx, variant="int8", max_new_tokens=3)
    d.min_new_tokens = 3
    decoder, steps = d.decoder, []

    class Spy:  # records (tokens in, logits' shape) of each decoder step
        def run(self, names, feeds):
            out = decoder.run(names, feeds)
            steps.append((feeds["inputs_embeds"].shape[1], out[0].shape))
            return out

    d.decoder = Spy()
    d.describe(IMAGE, PROMPT, HAZARD, time.monotonic() + 30)
    vocab = decoder.get_outputs()[0].shape[-1]
    assert steps[0] == (d.last_stats["prompt_tokens"], (1, 1, vocab))  # the prefill
    assert [s for s in steps[1:]] == [(1, (1, 1, vocab))] * 2


def test_an_encoder_exported_smaller_is_the_model_on_that_image_size(tiny, tmp_path):
    """`image_size` below the model's own: the export's positions are the model's own
    bucketing, so greedy decoding matches transformers given the same small image."""
    from coego_voice.vlm.base import small_image_budget
    from coego_voice.vlm.export import export_onnx
    from coego_voice.vlm.hf import TransformersDescriber
    from coego_voice.vlm.onnx import OnnxDescriber
    from tiny_models import IMAGE_SIZE, PATCH, SCALE

    small = IMAGE_SIZE // 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        export_onnx(tiny, tmp_path / "small", quantize=False, image_size=small)
    onnx = OnnxDescriber(tmp_path / "small", variant="fp32", max_new_tokens=8)
    tokens = (small // PATCH) ** 2 // SCALE ** 2
    assert onnx.image_size == small and onnx.processor.image_seq_len == tokens
    ref = TransformersDescriber(tiny, max_new_tokens=8)
    small_image_budget(ref.processor, small, tokens)
    deadline = time.monotonic() + 30
    assert onnx.describe(IMAGE, PROMPT, HAZARD, deadline) == \
        ref.describe(IMAGE, PROMPT, HAZARD, deadline)
    assert onnx.last_stats["prompt_tokens"] == ref.last_stats["prompt_tokens"]
    from coego_voice.vlm.base import processor_inputs

    inputs = processor_inputs(onnx.processor, IMAGE, PROMPT, "np")
    assert inputs["pixel_values"].shape[-1] == small
    assert assert_features_match(onnx, ref, inputs) == tokens
    from transformers import AutoProcessor

    saved = AutoProcessor.from_pretrained(tmp_path / "small", local_files_only=True)
    assert saved.image_seq_len == tokens  # the folder says what its encoder takes
    assert saved.image_processor.max_image_size == {"longest_edge": small}
    for bad in (0, small + 1, IMAGE_SIZE * 2):
        with pytest.raises(ValueError, match="image_size must be a multiple of"):
            export_onnx(tiny, tmp_path / f"bad{bad}", quantize=False, image_size=bad)
        assert not (tmp_path / f"bad{bad}").exists()  # refused before anything is written


@pytest.mark.parametrize("size", [256, 384, 448, 512])
def test_whole_image_positions_are_the_encoders_own_at_smolvlm_size(size):
    """The exporter's positions against the encoder's own bucketing (captured where they
    enter the position embedding), on SmolVLM-256M's 32 x 32 grid."""
    import torch
    from transformers import Idefics3VisionConfig
    from transformers.models.idefics3.modeling_idefics3 import Idefics3VisionEmbeddings

    from coego_voice.vlm.export import whole_image_positions
    from coego_voice.vlm.reference import VISION

    emb = Idefics3VisionEmbeddings(Idefics3VisionConfig(**VISION)).eval()
    side = size // VISION["patch_size"]
    seen = []
    hook = emb.position_embedding.register_forward_hook(lambda m, i, o: seen.append(i[0]))
    with torch.no_grad():
        emb(torch.zeros(1, 3, size, size), torch.ones(1, side, side, dtype=torch.bool))
    hook.remove()
    assert torch.equal(seen[0][0], whole_image_positions(emb, side))
