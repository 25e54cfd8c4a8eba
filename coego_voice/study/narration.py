"""Narration as the walker heard it, in numbers: one trial's figures from the voice loop's
records (the scheduler's heard timeline), and the hazards the user came near.

- `airtime_fraction`: seconds of speech that sounded over the trial's seconds (a cut
  utterance counts what played of it); earcons are counted apart (`earcon_count`);
- `speech_words_per_min`, `speech_messages_per_min`: utterances started;
- `safety_cues_cut`: safety cues cut off by an equal or lower priority (the scheduler's rule
  says never);
- `contradictions`: pairs of started utterances about one hazard naming different actions
  (stop, evade) within `COHERENCE_S`;
- `warned_in_time_rate`: of the head- or chest-height hazards the user came within
  `NEAR_M` of, the fraction with a completed warning (speech or earcon) placed on that
  hazard that ended at least `LEAD_S` before the closest approach. None when the user came
  near none.

Example:
    >>> recs = [{"t": 1.0, "event": "speak", "token": 1, "text": "Stop now.", "about": "x",
    ...          "action": "stop"},
    ...         {"t": 1.5, "event": "speech_end", "token": 1, "how": "ended", "played_s": 0.5}]
    >>> m = narration_metrics(recs, 10.0, [])
    >>> m["airtime_fraction"], m["speech_words_per_min"]
    (0.05, 12.0)
"""

from __future__ import annotations

from dataclasses import dataclass

from coego_voice.narrator import COHERENCE_S, CONTRADICTING, HUMAN_BANDS

NEAR_M = 1.0
LEAD_S = 1.0
PLACE_M = 0.6  # a warning is about a hazard when the point it reports is this near the solid


@dataclass(frozen=True)
class Approach:
    """The user's closest approach to one head- or chest-height solid."""

    solid: str
    t: float
    distance: float


@dataclass(frozen=True)
class Warning:
    """A completed warning of a body-height hazard: when it ended and which solid it was
    placed on (None when its point was near none)."""

    end: float
    solid: str | None


def narration_metrics(records: list[dict], duration_s: float, approaches: list[Approach],
                      warnings: list[Warning] = ()) -> dict:
    """The trial's narration figures (see the module docstring)."""
    starts = [r for r in records if r["event"] == "speak"]
    ends = [r for r in records if r["event"] == "speech_end"]
    minutes = max(duration_s, 1e-9) / 60.0
    airtime = sum(float(r["played_s"]) for r in ends)
    words = sum(len(r["text"].split()) for r in starts)
    near = [a for a in approaches if a.distance <= NEAR_M]
    warned = sum(any(w.solid == a.solid and w.end <= a.t - LEAD_S for w in warnings)
                 for a in near)
    return {
        "airtime_fraction": round(airtime / max(duration_s, 1e-9), 4),
        "earcon_count": sum(r["event"] == "earcon" for r in records),
        "speech_words_per_min": round(words / minutes, 2),
        "speech_messages_per_min": round(len(starts) / minutes, 2),
        "safety_cues_cut": sum(bool(r.get("safety")) and r["how"] == "cut"
                               and bool(r.get("cut_by_lower_or_equal")) for r in ends),
        "contradictions": contradictions(starts),
        "hazards_near": len(near),
        "hazards_warned": warned,
        "warned_in_time_rate": round(warned / len(near), 3) if near else None,
    }


def contradictions(starts: list[dict]) -> int:
    """Pairs of started utterances about one hazard naming different actions within
    COHERENCE_S."""
    acts = [(r["t"], r["about"], r["action"]) for r in starts
            if r.get("about") and r.get("action") in CONTRADICTING]
    return sum(1 for i, (t, about, action) in enumerate(acts)
               for t2, about2, action2 in acts[i + 1:]
               if about2 == about and action2 != action and t2 - t < COHERENCE_S)


def is_body_height_warning(record: dict) -> bool:
    """A started speech or earcon record warning of a hazard at torso or head height."""
    return record.get("band") in HUMAN_BANDS and record["event"] in ("speak", "earcon")


def heard_timeline(records: list[dict]) -> list[dict]:
    """One line per cue, in order: speech with how it ended (heard whole, cut and by what,
    stalled, unfinished at the end), earcons, and speech dropped unsaid with the reason."""
    lines: list[dict] = []
    by_token: dict[int, dict] = {}
    for r in records:
        if r["event"] == "speak":
            line = {"t": r["t"], "kind": "speech", "text": r["text"], "priority": r["priority"],
                    "how": "playing", "played_s": None, "duration_s": r["duration_s"]}
            by_token[r["token"]] = line
            lines.append(line)
        elif r["event"] == "speech_end" and r["token"] in by_token:
            line = by_token.pop(r["token"])
            line["how"] = r["how"] + (f" by {r['cut_by']}" if r.get("cut_by") else "")
            line["played_s"] = r["played_s"]
        elif r["event"] == "earcon":
            lines.append({"t": r["t"], "kind": "earcon", "text": r["name"], "how": "ended",
                          "played_s": r["duration_s"], "duration_s": r["duration_s"]})
        elif r["event"] == "speech_dropped":
            lines.append({"t": r["t"], "kind": "dropped", "text": r["text"],
                          "how": r["reason"], "played_s": 0.0, "duration_s": None})
    return lines


def format_timeline(lines: list[dict]) -> str:
    """The timeline as a listener would follow it, one cue a line."""
    out = []
    for e in lines:
        if e["kind"] == "speech":
            note = "" if e["how"] == "ended" else \
                f"  [{e['how']} after {e['played_s']:.1f} of {e['duration_s']:.1f} s]"
            out.append(f"  t={e['t']:5.1f} s  speech  \"{e['text']}\"{note}")
        elif e["kind"] == "earcon":
            out.append(f"  t={e['t']:5.1f} s  earcon  ({e['text']})")
        else:
            out.append(f"  t={e['t']:5.1f} s  dropped \"{e['text']}\"  [{e['how']}]")
    return "\n".join(out)
