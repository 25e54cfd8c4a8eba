"""Words for geometry, and grounding of a VLM's answer: the VLM names the obstacle, the depth
camera says where it is. A VLM sees no depth, so its own distance and side claims are dropped.

Example:
    >>> sentence("a wooden chair on your left, about 3 feet away", 1.04, 14.0, "legs")
    'Wooden chair, one metre ahead, slightly left.'
"""

from __future__ import annotations

import re

from coego_voice.messages import side_of

_NUMBER_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}

# Words that describe position, distance, or the question itself rather than the object.
_NOT_A_NAME = set("""
a an the this that these those there here it its it's is are was be being appears seems looks
like very close near nearby far ahead front in on at of to from your you my me i we see can
image picture photo scene view camera obstacle object thing something item left right center
centre middle side relative position located directly straight approximately about around
roughly just slightly meter meters metre metres foot feet inch inches cm m away distance
and with which what where briefly describe there's it’s up down top bottom behind beside next
half one two three four five six seven eight nine ten
""".split())
REFUSALS = re.compile(r"\b(sorry|cannot|can't|unable|not sure|no obstacle|nothing|"
                       r"path is clear|way is clear|all clear)\b")
_WORD = re.compile(r"[a-z][a-z\-]*")


def distance_words(metres: float) -> str:
    """Rounded to the half metre, spoken: 'half a metre', 'one and a half metres'."""
    if metres < 0.4:
        return "very close"
    halves = max(1, round(metres * 2))
    whole, half = divmod(halves, 2)
    if whole == 0:
        return "half a metre"
    name = _NUMBER_WORDS.get(whole, str(whole))
    if half:
        return f"{name} and a half metres"
    return f"{name} metre" if whole == 1 else f"{name} metres"


def direction_words(bearing_deg: float) -> str:
    """'ahead', 'ahead, slightly left' or 'to your left' (positive bearing = left)."""
    side = side_of(bearing_deg)
    if side == "ahead":
        return "ahead"
    return f"ahead, slightly {side}" if abs(bearing_deg) < 30 else f"to your {side}"


def height_words(band: str) -> str:
    """How the height band is said; the legs band is the default and left unsaid."""
    return {"legs": "", "torso": "at waist height", "head": "at head height"}[band]


def obstacle_label(text: str, max_words: int = 3) -> str | None:
    """The object's name from a VLM answer, or None for empty, refusing or 'clear' answers."""
    if not text or not text.strip():
        return None
    low = text.lower()
    if REFUSALS.search(low):
        return None
    for part in re.split(r"[.!?;:\n]", low):
        picked: list[str] = []
        for word in _WORD.findall(part):
            if word in _NOT_A_NAME or len(word) < 2:
                if picked:
                    break
                continue
            picked.append(word)
            if len(picked) == max_words:
                break
        if picked:
            return " ".join(picked)
    return None


def sentence(vlm_text: str | None, distance: float, bearing_deg: float, band: str) -> str:
    """'<Label>, <distance> <direction>[, <height>].' with 'Obstacle' when no label."""
    label = obstacle_label(vlm_text or "") or "obstacle"
    parts = [label[0].upper() + label[1:], f"{distance_words(distance)} {direction_words(bearing_deg)}"]
    height = height_words(band)
    if height:
        parts.append(height)
    return ", ".join(parts) + "."


def urgent_text(side: str, band: str) -> str:
    """The cached urgent cue for a side and height band: 'Stop. Obstacle ahead, head height.'"""
    where = "ahead" if side == "ahead" else f"on your {side}"
    height = {"legs": "low", "torso": "waist height", "head": "head height"}[band]
    return f"Stop. Obstacle {where}, {height}."


_BAND_WORDS = {"legs": "leg height", "torso": "waist height", "head": "head height"}


def override_text(braking: bool, side: str, band: str) -> str:
    """What the robot does and why: 'Stopping: obstacle at head height, ahead.'"""
    where = "ahead" if side == "ahead" else f"on your {side}"
    action = "Stopping" if braking else "Stepping around"
    return f"{action}: obstacle at {_BAND_WORDS[band]}, {where}."


def urgent_cache_keys() -> dict[str, str]:
    """Every urgent cue synthesized at start-up, by cache key."""
    keys = {}
    for side in ("left", "ahead", "right"):
        for band in ("legs", "torso", "head"):
            keys[f"urgent:{side}:{band}"] = urgent_text(side, band)
            keys[f"brake:{side}:{band}"] = override_text(True, side, band)
            keys[f"evade:{side}:{band}"] = override_text(False, side, band)
    keys.update(STATUS_PHRASES)
    return keys


STATUS_PHRASES = {
    "status:brake": "Stop. Obstacle at body height.",
    "status:evade": "Careful, stepping around an obstacle.",
    "status:resume": "Going on.",
    "status:stale": "Camera lost, stopping.",
    "status:robot_lost": "Stop. The robot is not responding.",
    "status:estop": "Emergency stop.",
    "status:blind": "Camera view blocked. Take care.",
    "status:clear": "Path clear.",
    "status:coverage": "Phone pointing down: I may miss obstacles at head height.",
    "status:single_file": "Narrow passage. Step in behind me.",
    "status:side_by_side": "Walk beside me again.",
}
