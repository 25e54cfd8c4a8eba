"""Prompt files: loaded by name, variables validated."""

import pytest

from coego_voice.prompts import PromptError, load_prompt, prompts_dir


def test_paper_prompt_is_the_default_text():
    p = load_prompt("paper")
    assert p.render() == ("An obstacle is very close. Briefly describe what it is and its "
                          "relative position.")


def test_every_shipped_prompt_loads():
    names = sorted(p.stem for p in prompts_dir().glob("*.toml"))
    assert {"paper", "terse", "geometry", "hanging"} <= set(names)
    text = load_prompt("geometry").render(distance="one metre", side="ahead", height="waist")
    assert "one metre ahead" in text


def test_unknown_variable_and_unknown_name_are_clear_errors(tmp_path):
    (tmp_path / "bad.toml").write_text('text = "Obstacle at {colour}"\n')
    with pytest.raises(PromptError, match=r"bad.toml.*colour"):
        load_prompt("bad", tmp_path)
    (tmp_path / "empty.toml").write_text('version = 1\n')
    with pytest.raises(PromptError, match="'text'"):
        load_prompt("empty", tmp_path)
    with pytest.raises(PromptError, match="unknown prompt 'nope'"):
        load_prompt("nope", tmp_path)
