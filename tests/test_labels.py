"""The obstacle's name out of a small VLM's one-sentence answer (phrasing.obstacle_label):
answers of the kind SmolVLM, moondream and LLaVA really give, the refusals and non-answers
that must leave the robot saying plain 'Obstacle', and properties over arbitrary text."""

from __future__ import annotations

import doctest
import re

import pytest

from coego_voice import phrasing
from coego_voice.phrasing import _NOT_A_NAME, obstacle_label, sentence

try:
    from hypothesis import given, settings
    from hypothesis import strategies as st
except ImportError:  # a dev tool, not a declared dependency: the table still runs
    given = None

# The expected labels were written down as a listener would want them, before the code.
NAMED = [
    # carrier phrases in front of the noun phrase
    ("The image shows a wooden chair.", "wooden chair"),
    ("This image shows a hanging lamp.", "hanging lamp"),
    ("The picture shows a tree branch.", "tree branch"),
    ("In the image, there is a cardboard box on the floor.", "cardboard box"),
    ("There is a chair in front of you.", "chair"),
    ("There's an office chair on your left.", "office chair"),
    ("There\u2019s a trash can ahead.", "trash can"),
    ("There are two chairs near the wall.", "chairs"),
    ("I can see a bicycle.", "bicycle"),
    ("I see a table about 1 metre away.", "table"),
    ("We can see a door.", "door"),
    ("This is a picture of a sofa.", "sofa"),
    ("This is a photo of a fire hydrant.", "fire hydrant"),
    ("This is a trash bin.", "trash bin"),
    ("It is a glass door.", "glass door"),
    ("It\u2019s a staircase.", "staircase"),
    ("It looks like a plastic bag.", "plastic bag"),
    ("It appears to be a traffic cone.", "traffic cone"),
    ("The obstacle is a low wall.", "low wall"),
    ("The object is a suitcase.", "suitcase"),
    ("A close-up of a potted plant.", "potted plant"),
    ("An image of a parked car.", "parked car"),
    ("A photo of a person walking towards the camera.", "person"),
    ("a picture of a bench", "bench"),
    ("The image depicts a pillar in the middle of the hallway.", "pillar"),
    ("The closest obstacle is a shopping cart.", "shopping cart"),
    ("On your left, there is a bicycle.", "bicycle"),
    ("In front of you is a stroller.", "stroller"),
    ("Yes, there is a table.", "table"),
    ("An object that looks like a fire extinguisher.", "fire extinguisher"),
    ("The obstacle in front of you is a chair.", "chair"),
    ("I can make out a bicycle.", "bicycle"),
    ("A chair can be seen on the left.", "chair"),
    ("A close up of a chair", "chair"),
    ("Closeup of a chair.", "chair"),
    ("A blurry image of a chair.", "chair"),
    ("Caution: a wet floor sign.", "wet floor sign"),
    # position, distance and what follows the noun phrase are dropped
    ("A wooden chair on your left, about 3 feet away", "wooden chair"),
    ("A chair, 3 meters to the right.", "chair"),
    ("A lamp hanging from the ceiling.", "lamp"),
    ("A tree branch at head height, slightly to the right.", "tree branch"),
    ("Some boxes stacked in the corner.", "boxes"),
    ("Several chairs.", "chairs"),
    ("A door that is open.", "door"),
    ("A dog on a leash.", "dog"),
    ("A cat sleeping on a mat.", "cat"),
    ("A woman pushing a stroller.", "woman"),
    ("A garbage can next to a lamp post.", "garbage can"),
    ("It's a small, wooden stool.", "small wooden stool"),
    ("Stairs going down.", "stairs"),
    ("A table and a chair.", "table"),
    ("A low-hanging branch.", "low-hanging branch"),
    ("A person.", "person"),
    ("It is not a chair, it is a table.", "table"),
    # at most three words: the head noun and the words nearest it
    ("A large brown wooden chair.", "brown wooden chair"),
    # model junk around the answer
    ("Chair.<end_of_utterance>", "chair"),
    ("Assistant: a chair", "chair"),
    ("Answer: A wooden chair", "wooden chair"),
    ('"A cardboard box."', "cardboard box"),
    ("'bollard'", "bollard"),
    ("**Chair**", "chair"),
    ("1. A chair", "chair"),
    ("Label: 'Chair'", "chair"),
    ("A CHAIR", "chair"),
    ("User: Describe the obstacle. Assistant: A bin.", "bin"),
    (" A recycling bin.</s>", "recycling bin"),
]

NOT_NAMED = [
    "",
    "   \n",
    "I'm sorry, I can't help with that.",
    "I\u2019m sorry, I can\u2019t see the image.",
    "I cannot determine what the obstacle is.",
    "I don't know.",
    "Unable to tell.",
    "I'm not sure.",
    "I'm not sure, but it might be a chair.",  # a hedged guess is not spoken as a name
    "No obstacle.",
    "There are no obstacles in front of you.",
    "Nothing.",
    "The path is clear.",
    "The path ahead is clear.",
    "All clear!",
    "Unknown",
    "N/A",
    "None",
    "?",
    "...",
    "<end_of_utterance>",
    "On the left.",
    "Ahead, about one metre.",
    "It is very close.",
    "It is in front of you, near the wall.",
    "Describe the obstacle.",
    "Briefly describe what it is and its relative position.",
    "Name the obstacle in front of you in at most five words.",
    "Yes",
    "No.",
    "It is an obstacle.",
    "An object.",
    "A large object on the left.",
    "A black object on the table.",
    "Something.",
    "It is hanging from the ceiling.",
    "The image is too dark to see anything.",
]

# The carrier phrases a small VLM puts before the name; each is stripped.
CARRIERS = [
    "The image shows", "This image shows", "The picture shows", "In the image, there is",
    "There is", "There's", "There\u2019s", "There are", "I can see", "I see", "We can see",
    "This is a picture of", "This is a photo of", "This is", "It is", "It's", "It looks like",
    "It appears to be", "The obstacle is", "The object is", "A close-up of", "An image of",
    "A photo of", "a picture of", "In this image, I can see", "The image shows that there is",
]
# 'can' is a carrier word in 'I can see' and the noun in 'trash can'.
CARRIER_WORDS = {w for c in CARRIERS for w in re.findall(r"[a-z]+", c.lower())} - {"s", "can"}
TAILS = ["on your left", "about 1 metre away", "in front of you", "ahead", "near the wall",
         "at head height", "to the right, about two meters away", "hanging from above"]
WORD = re.compile(r"[a-z]+(?:-[a-z]+)*")


@pytest.mark.parametrize("answer, label", NAMED)
def test_carrier_phrases_are_stripped_and_the_noun_phrase_kept(answer, label):
    assert obstacle_label(answer) == label


@pytest.mark.parametrize("answer", NOT_NAMED)
def test_refusals_and_non_answers_name_nothing(answer):
    assert obstacle_label(answer) is None


@pytest.mark.parametrize("carrier", CARRIERS)
@pytest.mark.parametrize("name", ["chair", "cardboard box", "hanging lamp"])
def test_every_carrier_phrase_is_stripped_before_any_name(carrier, name):
    assert obstacle_label(f"{carrier} a {name}.") == name
    assert obstacle_label(f"{carrier.upper()} THE {name.upper()}") == name


@pytest.mark.parametrize("tail", TAILS)
def test_position_and_distance_after_the_name_are_dropped(tail):
    assert obstacle_label(f"A tree branch {tail}.") == "tree branch"
    assert obstacle_label(f"A tree branch, {tail}.") == "tree branch"


@pytest.mark.parametrize("answer, label", NAMED)
def test_the_label_does_not_depend_on_the_answers_case(answer, label):
    assert obstacle_label(answer.upper()) == obstacle_label(answer.lower()) == label


def test_max_words_keeps_the_head_noun():
    assert obstacle_label("The image shows a wooden office chair.", max_words=1) == "chair"
    assert obstacle_label("The image shows a wooden office chair.", max_words=2) == "office chair"
    assert obstacle_label("The image shows a wooden office chair.") == "wooden office chair"


def test_the_spoken_sentence_uses_the_label_or_says_obstacle():
    assert sentence("The image shows a wooden chair.", 1.04, 14.0, "legs") == \
        "Wooden chair, one metre ahead, slightly left."
    assert sentence("I'm sorry, I cannot tell.", 2.0, 0.0, "head") == \
        "Obstacle, two metres ahead, at head height."
    assert sentence(None, 2.0, 0.0, "legs") == "Obstacle, two metres ahead."


def test_the_phrasing_docstring_example_runs():
    result = doctest.testmod(phrasing, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def _well_formed(label, max_words):
    if label is None:
        return True
    words = label.split(" ")
    return (1 <= len(words) <= max_words and all(WORD.fullmatch(w) for w in words)
            and not any(w in _NOT_A_NAME or w in CARRIER_WORDS for w in words))


if given is not None:
    FRAGMENTS = st.sampled_from(CARRIERS + TAILS + [a for a, _ in NAMED] + NOT_NAMED
                                + [",", ".", "<end_of_utterance>", "**", "\n", "1.", "a", "the"])

    @settings(max_examples=400, deadline=None)
    @given(st.text(), st.integers(1, 5))
    def test_arbitrary_text_never_raises_and_gives_a_short_lowercase_name_or_none(text, n):
        assert _well_formed(obstacle_label(text, max_words=n), n)

    @settings(max_examples=400, deadline=None)
    @given(st.lists(FRAGMENTS, max_size=8).map(" ".join), st.integers(1, 5))
    def test_answer_like_text_gives_a_name_free_of_carrier_and_stop_words_or_none(text, n):
        assert _well_formed(obstacle_label(text, max_words=n), n)

    @settings(max_examples=200, deadline=None)
    @given(st.lists(FRAGMENTS, max_size=4).map(" ".join),
           st.sampled_from(["I'm sorry", "I cannot tell", "I don't know", "not sure",
                            "No obstacle", "The path is clear"]))
    def test_a_refusal_anywhere_in_the_answer_names_nothing(text, refusal):
        assert obstacle_label(f"{text} {refusal}, {text}") is None
else:
    @pytest.mark.skip(reason="hypothesis is not installed")
    def test_properties_over_arbitrary_text():
        pass
