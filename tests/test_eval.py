"""Prompt evaluation end to end without real weights: the geometric describer on the
simulator's set and the real frames, the tiny test VLM for the plumbing, and every way the
inputs can be wrong (a clear error naming the file, nothing written)."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from coego_voice.cli import main
from coego_voice.evaluation.dataset import EvalSetError, load_eval_set
from coego_voice.evaluation.generate import make_eval_set
from coego_voice.evaluation.scoring import claimed_distance, claimed_side, label_match, score
from coego_voice.prompts import prompt_names

REAL = Path(__file__).parent / "data" / "realsense_floor_eval"


@pytest.fixture(scope="module")
def sim_set(tmp_path_factory):
    return make_eval_set(tmp_path_factory.mktemp("sets") / "sim", seed=3, frames=12)


def run(dataset: Path, out: Path, *extra: str) -> int:
    return main(["eval-prompts", "--dataset", str(dataset), "--out", str(out), "--tts", "fake",
                 "--quiet", *extra])


def test_the_four_prompts_exist():
    assert {"paper", "terse", "geometry", "hanging"} <= set(prompt_names())


def test_geometric_on_the_simulator_set(sim_set, tmp_path):
    out = tmp_path / "eval"
    assert run(sim_set, out) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert {s["prompt"] for s in summary} == set(prompt_names())
    for s in summary:
        assert s["triggered"] == 12  # every labelled solid is within the trigger's reach
        assert s["side_agreement"] == 1.0 and s["side_claims"] == 12  # never wrong about where
        assert s["wrong_position_rate"] == 0.0
        assert s["label_accuracy"] == 0.0  # it names nothing
        assert s["total_ms_p50"] is not None and s["spoken_s_mean"] > 0.5
    rows = list(csv.DictReader((out / "answers.csv").open()))
    assert len(rows) == 12 * len(prompt_names())
    assert all(r["spoken"].startswith("Obstacle, ") for r in rows)
    html = (out / "report.html").read_text()
    assert html.count("<h3>") == 12 and html.count("data:image/png;base64") == 4
    assert "Recommended" in (out / "summary.md").read_text()


def test_the_simulator_set_knows_what_it_rendered(sim_set):
    s = load_eval_set(sim_set)
    kinds = {f.label.label for f in s.frames}
    assert kinds == {"cabinet", "chair", "box", "pole", "lamp", "branch"}
    assert {f.label.band for f in s.frames if f.label.label in ("lamp", "branch")} == {"head"}
    assert {f.label.side for f in s.frames} == {"left", "ahead", "right"}
    assert all(0.5 < f.label.distance_m < 1.3 for f in s.frames)


def test_geometric_on_the_real_frames(tmp_path):
    out = tmp_path / "real"
    assert run(REAL, out, "--prompts", "paper") == 0
    (s,) = json.loads((out / "summary.json").read_text())
    assert s["frames"] == 10 and s["triggered"] == 8  # 000005 and 000006 are beyond 1.2 m
    assert s["side_agreement"] == 1.0 and s["side_vs_truth"] == 1.0


def test_tiny_vlm_fills_the_latency_columns(sim_set, tmp_path, tiny_smolvlm):
    out = tmp_path / "tiny"
    assert run(sim_set, out, "--prompts", "terse,geometry", "--model", "smolvlm-256m",
               "--model-path", str(tiny_smolvlm), "--max-new-tokens", "4") == 0
    rows = list(csv.DictReader((out / "answers.csv").open()))
    assert len(rows) == 24 and {r["describer"] for r in rows} == {"transformers:tiny-smolvlm"}
    for r in rows:
        assert float(r["preprocess_ms"]) > 0 and float(r["generate_ms"]) > 0
        assert float(r["total_ms"]) >= float(r["generate_ms"])
        assert r["spoken"].endswith(".")  # grounded: whatever it said, a sentence is spoken


def test_similarity_with_a_sentence_encoder(sim_set, tmp_path):
    pytest.importorskip("transformers")
    from coego_voice.evaluation.similarity import Similarity
    from tiny_models import build_tiny_sentence_encoder

    folder = build_tiny_sentence_encoder(tmp_path / "encoder")
    sim = Similarity(folder)
    assert sim("chair", ["chair"]) == pytest.approx(1.0, abs=1e-5)
    assert -1.0 <= sim("a box ahead", ["lamp"]) < 1.0
    out = tmp_path / "with-sim"
    assert run(sim_set, out, "--prompts", "paper", "--embedder", str(folder)) == 0
    (s,) = json.loads((out / "summary.json").read_text())
    assert s["similarity"] is not None


@pytest.mark.parametrize("breakage, message", [
    ("labels", "side must be one of"),
    ("frame", "is missing"),
    ("prompt", "unknown prompt 'nope'"),
    ("model", "unknown model 'nope'"),
])
def test_bad_inputs_are_clear_errors_and_write_nothing(sim_set, tmp_path, capsys, breakage,
                                                       message):
    broken = tmp_path / "set"
    shutil.copytree(sim_set, broken)
    extra = []
    if breakage == "labels":
        path = broken / "labels" / "000002.toml"
        path.write_text(path.read_text().replace('side = "', 'side = "up'))
    elif breakage == "frame":
        (broken / "depth" / "000004.png").unlink()
    elif breakage == "prompt":
        extra = ["--prompts", "paper,nope"]
    else:
        extra = ["--model", "geometric,nope"]
    out = tmp_path / "out"
    assert run(broken, out, *extra) == 2
    err = capsys.readouterr().err
    assert message in err
    if breakage in ("labels", "frame"):
        assert ("000002.toml" if breakage == "labels" else "000004.toml") in err
    assert not out.exists()
    assert not list(tmp_path.glob(".out.*"))


def test_an_unrelated_output_folder_is_not_overwritten(sim_set, tmp_path, capsys):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("precious")
    assert run(sim_set, out, "--prompts", "terse") == 2
    assert "not an earlier evaluation output" in capsys.readouterr().err
    assert (out / "chapter1.tex").read_text() == "precious"


def test_make_eval_set_refuses_a_non_empty_folder(tmp_path, capsys):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "f").write_text("")
    assert main(["make-eval-set", "--out", str(tmp_path / "x")]) == 2
    assert "not empty" in capsys.readouterr().err


def test_labels_file_errors_name_the_file(tmp_path):
    from coego_voice.evaluation.dataset import write_example

    root = write_example(tmp_path / "s")
    (root / "labels" / "000000.toml").write_text('label = "box"\nside = "ahead"\n'
                                                 'band = "legs"\ndistance_m = -1\n')
    with pytest.raises(EvalSetError, match=r"000000.toml: distance_m"):
        load_eval_set(root)
    (root / "labels" / "000000.toml").write_text('label = "box"\ncolour = "red"\n')
    with pytest.raises(EvalSetError, match=r"unknown key\(s\) \['colour'\]"):
        load_eval_set(root)


@pytest.mark.parametrize("answer, side, distance", [
    ("Obstacle, one metre ahead, slightly right.", "right", 1.0),
    ("a chair on your left, about 3 feet away", "left", 0.914),
    ("It is 80 cm in front of you", "ahead", 0.8),
    ("one and a half metres to the left or right", "both", 1.5),
    ("a lamp", None, None),
])
def test_position_claims(answer, side, distance):
    assert claimed_side(answer) == side
    assert claimed_distance(answer) == distance


def test_scores():
    assert label_match("Some chairs.", ("chair",)) and not label_match("armchair", ("chair",))
    assert label_match("a rocking chair", ("rocking chair", "chair"))
    s = score("A box on the left, 3 metres away", ("box",), "right", 0.8, "legs", "right")
    assert s["label_ok"] and s["wrong_position"] and s["invented_position"]
    assert s["side_agrees"] is False and not s["empty_or_refusal"]
    s = score("Sorry, I cannot tell.", ("box",), "ahead", 0.8, "legs", "ahead")
    assert s["empty_or_refusal"] and not s["named"] and s["side_agrees"] is None
