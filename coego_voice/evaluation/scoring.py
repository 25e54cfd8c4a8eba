"""Scoring one answer of a describer: is the obstacle's name right, and does the answer claim
a position (side, distance, height) that the depth camera contradicts?

A VLM sees no depth: the narrator never speaks its position claims, but a prompt that makes
the model invent positions is a worse prompt, so they are counted here.

Example:
    >>> claimed_side("a chair on your left"), claimed_distance("about 3 feet away")
    ('left', 0.914)
    >>> label_match("Two cardboard boxes.", ("box", "carton"))
    True
"""

from __future__ import annotations

import re

from coego_voice.phrasing import REFUSALS, obstacle_label

_TOKEN = re.compile(r"[a-z]+(?:-[a-z]+)?")
_NUMBER = {"half": 0.5, "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6,
           "seven": 7, "eight": 8, "nine": 9, "ten": 10, "a": 1}
_UNIT = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0, "cm": 0.01,
         "centimeters": 0.01, "centimetres": 0.01, "foot": 0.3048, "feet": 0.3048,
         "ft": 0.3048, "inch": 0.0254, "inches": 0.0254}
_DIGITS = re.compile(r"(\d+(?:\.\d+)?)\s*(m|meters?|metres?|cm|centimet(?:er|re)s|feet|foot|ft|"
                     r"inch(?:es)?)\b")
_WORDED = re.compile(r"\b(half|one|two|three|four|five|six|seven|eight|nine|ten|a)"
                     r"(?:\s+and\s+a\s+(half))?\s+(?:a\s+)?(meters?|metres?|feet|foot)\b")
_AHEAD = re.compile(r"\b(ahead|in front|straight|directly|center|centre|middle)\b")
_BANDS = {"head": re.compile(r"\b(head height|overhead|above|hanging|hangs|ceiling|head)\b"),
          "torso": re.compile(r"\b(waist|chest|torso|hip|table height)\b"),
          "legs": re.compile(r"\b(on the floor|on the ground|floor|ground|low|knee|shin|leg)\b")}


def _stem(word: str) -> str:
    for suffix in ("es", "s"):
        if word.endswith(suffix) and len(word) > len(suffix) + 2:
            return word[: -len(suffix)]
    return word


def tokens(text: str) -> list[str]:
    return [_stem(w) for w in _TOKEN.findall(text.lower())]


def label_match(answer: str, names) -> bool:
    """True when the answer contains the label or a synonym (whole words, plurals folded;
    a multi-word name must appear as a phrase)."""
    said = " " + " ".join(tokens(answer)) + " "
    return any(f" {' '.join(tokens(name))} " in said for name in names if tokens(name))


def claimed_side(answer: str) -> str | None:
    """'left', 'right', 'ahead', 'both' (left and right: self-contradicting) or None."""
    low = answer.lower()
    left, right = bool(re.search(r"\bleft\b", low)), bool(re.search(r"\bright\b", low))
    if left and right:
        return "both"
    if left or right:
        return "left" if left else "right"
    return "ahead" if _AHEAD.search(low) else None


def claimed_distance(answer: str) -> float | None:
    """The first distance the answer states, in metres (digits or words), or None."""
    low = answer.lower()
    m = _DIGITS.search(low)
    w = _WORDED.search(low)
    if m and (not w or m.start() <= w.start()):
        unit = m.group(2)
        factor = _UNIT.get(unit, _UNIT.get(unit.rstrip("s"), 1.0))
        return round(float(m.group(1)) * factor, 3)
    if w:
        value = _NUMBER[w.group(1)] + (0.5 if w.group(2) else 0.0)
        return round(value * _UNIT[w.group(3)], 3)
    return None


def claimed_band(answer: str) -> str | None:
    low = answer.lower()
    found = [band for band, pattern in _BANDS.items() if pattern.search(low)]
    return found[0] if len(found) == 1 else None


def distance_wrong(claimed: float, measured: float) -> bool:
    """Off by more than half a metre and more than half the measured distance."""
    return abs(claimed - measured) > max(0.5, 0.5 * measured)


def score(answer: str, names, geometry_side: str, distance: float, band: str,
          true_side: str) -> dict:
    """The per-answer columns of the report."""
    answer = answer or ""
    side = claimed_side(answer)
    dist = claimed_distance(answer)
    said_band = claimed_band(answer)
    wrong_side = side is not None and side != geometry_side
    invented = (dist is not None and distance_wrong(dist, distance)) or \
        (said_band is not None and said_band != band)
    return {"label_ok": label_match(answer, names),
            "claimed_side": side or "", "side_agrees": None if side is None else not wrong_side,
            "side_matches_truth": None if side is None else side == true_side,
            "claimed_distance_m": dist, "claimed_band": said_band or "",
            "wrong_position": wrong_side, "invented_position": invented,
            "named": obstacle_label(answer) is not None,
            "empty_or_refusal": not answer.strip() or bool(REFUSALS.search(answer.lower())),
            "words": len(answer.split())}
