"""A stand-in for SmolVLM-256M-Instruct with its exact architecture and random weights, for
timing the VLM back-ends where the real weights are not (`coego bench --vlm`). At equal
sequence lengths random weights cost the same compute as trained ones; only the words differ.

The sizes are those of the published model: the SigLIP base-patch16-512 vision encoder, the
Idefics3 connector (pixel shuffle by 4, then one linear layer) and the SmolLM2-135M decoder,
as stated in HuggingFaceTB/SmolVLM-256M-Instruct's model card and config.json (vision:
768 wide, 12 layers of 12 heads, MLP 3072, 16 px patches of a 512 px image; text: 576 wide,
30 layers, 9 heads over 3 key-value heads, MLP 1536, vocabulary 49,280, RoPE theta 100,000;
lm_head not tied). They are written here, not downloaded: this machine never reaches the Hub.

The tokenizer is trained on the spot on the prompts' words (so a prompt is about as many
tokens as with the real one) and padded with placeholder tokens to the real vocabulary, so
the embedding and the output layer have their real sizes. One 512 px image without splitting
is 64 image tokens, as on the robot.

Built once into the user's cache folder (`$XDG_CACHE_HOME/coego`, else `~/.cache/coego`):
the transformers checkpoint and the project's own ONNX export of it, at fp32 and int8, and an
int8 export whose encoder takes 384 px (`SMALL_IMAGE`, 36 image tokens), the image-size lever.

Example:
    >>> reference_dir().name
    'smolvlm-256m-random'
"""

from __future__ import annotations

import os
from pathlib import Path

# HuggingFaceTB/SmolVLM-256M-Instruct, config.json (see the module's docstring)
VISION = dict(hidden_size=768, intermediate_size=3072, num_hidden_layers=12,
              num_attention_heads=12, image_size=512, patch_size=16)
TEXT = dict(model_type="llama", hidden_size=576, intermediate_size=1536, num_hidden_layers=30,
            num_attention_heads=9, num_key_value_heads=3, vocab_size=49_280,
            max_position_embeddings=8192, rope_theta=100_000.0, rms_norm_eps=1e-5,
            tie_word_embeddings=False)
SCALE_FACTOR = 4  # (512 / 16)^2 = 1024 patches -> 64 image tokens
IMAGE_TOKENS = (VISION["image_size"] // VISION["patch_size"]) ** 2 // SCALE_FACTOR ** 2
SMALL_IMAGE = 384  # px: (384 / 16)^2 / 4^2 = 36 image tokens

SPECIAL = ["<unk>", "<|im_start|>", "<end_of_utterance>", "<image>", "<fake_token_around_image>",
           "<global-img>"] + [f"<row_{i + 1}_col_{j + 1}>" for i in range(6) for j in range(6)]
CHAT_TEMPLATE = (
    "<|im_start|>{% for m in messages %}{{ m['role'] | capitalize }}:"
    "{% for c in m['content'] %}{% if c['type'] == 'image' %}<image>{% else %}{{ c['text'] }}"
    "{% endif %}{% endfor %}<end_of_utterance>\n{% endfor %}"
    "{% if add_generation_prompt %}Assistant:{% endif %}")
VERSION = 6  # bump when what is built changes: the cache is rebuilt


def cache_root() -> Path:
    """The user's cache folder for Co-Ego."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "coego"


def reference_dir() -> Path:
    return cache_root() / "smolvlm-256m-random"


def _corpus() -> list[str]:
    from coego_voice.prompts import load_prompt, prompt_names

    prompts = [load_prompt(name).text for name in prompt_names()]
    words = ("a chair table door box lamp branch person bicycle wall shelf cabinet sign "
             "on the left right ahead above below close near far metre metres hanging low")
    return (prompts + [words, "User: Assistant:"]) * 20


def reference_config(pad: int = 0, bos: int = 1, eos: int = 2, image: int = 3):
    """The transformers config of SmolVLM-256M's architecture, with these token ids."""
    from transformers import Idefics3Config

    return Idefics3Config(
        vision_config=VISION,
        text_config={**TEXT, "pad_token_id": pad, "bos_token_id": bos, "eos_token_id": eos},
        scale_factor=SCALE_FACTOR, image_token_id=image, pad_token_id=pad,
        tie_word_embeddings=False)


def make_processor(corpus: list[str], image_size: int, image_tokens: int,
                   train_vocab: int, pad_to: int = 0, chat_template: str = CHAT_TEMPLATE):
    """An Idefics3 processor with a byte-level BPE tokenizer trained here on `corpus`
    (`train_vocab` entries at most), SmolVLM's special tokens, placeholder tokens up to
    `pad_to`, and one unsplit image of `image_size` px as `image_tokens` tokens."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import Idefics3ImageProcessor, Idefics3Processor, PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE(unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    tok.train_from_iterator(corpus, trainers.BpeTrainer(
        vocab_size=train_vocab, special_tokens=SPECIAL,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=tok, unk_token="<unk>",
                                        bos_token="<|im_start|>", eos_token="<end_of_utterance>",
                                        pad_token="<unk>")
    tokenizer.add_special_tokens({"additional_special_tokens": SPECIAL[3:]})
    if pad_to > len(tokenizer):
        tokenizer.add_tokens([f"<unused_{i}>" for i in range(pad_to - len(tokenizer))])
    return Idefics3Processor(
        image_processor=Idefics3ImageProcessor(
            do_image_splitting=False, size={"longest_edge": image_size},
            max_image_size={"longest_edge": image_size}),
        tokenizer=tokenizer, image_seq_len=image_tokens, chat_template=chat_template)


def build_reference(folder: Path | None = None, seed: int = 0) -> Path:
    """The random SmolVLM-256M checkpoint (`hf/`) and its ONNX export (`onnx/`, fp32 and
    int8) under `folder`, built unless already there; returns `folder`."""
    folder = folder or reference_dir()
    done = folder / f"built-v{VERSION}"
    if done.is_file():
        return folder
    import torch
    from transformers import Idefics3ForConditionalGeneration

    from coego_voice.vlm.export import export_onnx

    processor = make_processor(_corpus(), VISION["image_size"], IMAGE_TOKENS, train_vocab=2000,
                               pad_to=TEXT["vocab_size"])
    tokenizer = processor.tokenizer
    config = reference_config(pad=tokenizer.pad_token_id, bos=tokenizer.bos_token_id,
                              eos=tokenizer.eos_token_id,
                              image=tokenizer.convert_tokens_to_ids("<image>"))
    torch.manual_seed(seed)
    model = Idefics3ForConditionalGeneration(config).eval()
    hf = folder / "hf"
    hf.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(hf)
    processor.save_pretrained(hf)
    export_onnx(hf, folder / "onnx-model", quantize=True)
    small = export_onnx(hf, folder / f"onnx-model-{SMALL_IMAGE}", quantize=True,
                        image_size=SMALL_IMAGE)
    for fp32 in (small / "onnx").glob("*.onnx"):
        if not fp32.stem.endswith("_int8"):
            fp32.unlink()  # only its int8 is timed
    done.write_text("ok\n")
    return folder
