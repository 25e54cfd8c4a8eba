"""Earcons: short non-speech cues for what the robot does, made in code at start-up.

Speech masks the street sounds a blind walker navigates by, and a rigid handle already says
that the robot stops or steps aside; a cue of a tenth of a second confirms it without taking
the user's ears (Mascetti et al., IJHCS 2016: a hybrid that turns frequent speech into short
cues did best). Each cue is at most `MAX_S` long, with 5 ms raised-cosine edges (no clicks);
the sidesteps sound on their side.

- `brake`: two falling tones (660 -> 440 Hz);
- `resume`: the same two tones rising (440 -> 660 Hz);
- `evade_left`, `evade_right`: a rising sweep (500 -> 900 Hz), panned to that side
  (`evade`: centred, for a sidestep whose side is not known);
- `zone`: one short high tick (1 kHz): brake <-> sidestep within one override.

Example:
    >>> cues = make_earcons()
    >>> sorted(cues), max(a.duration_s for a in cues.values()) <= MAX_S
    (['brake', 'evade', 'evade_left', 'evade_right', 'resume', 'zone'], True)
"""

from __future__ import annotations

import numpy as np

from coego_voice.audio import Audio, pan

MAX_S = 0.15
LEVEL = 0.35  # of full scale: audible over a street, below the speech's peaks
EDGE_S = 0.005


def _envelope(n: int, sample_rate: int) -> np.ndarray:
    edge = min(n // 2, int(EDGE_S * sample_rate))
    env = np.ones(n, np.float32)
    ramp = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, edge, dtype=np.float32))
    env[:edge], env[n - edge:] = ramp, ramp[::-1]
    return env


def _tone(f0: float, f1: float, seconds: float, sample_rate: int) -> np.ndarray:
    """A sine sweeping linearly from f0 to f1 Hz, enveloped."""
    n = int(seconds * sample_rate)
    freq = np.linspace(f0, f1, n, dtype=np.float64)
    phase = 2 * np.pi * np.cumsum(freq) / sample_rate
    return (np.sin(phase) * _envelope(n, sample_rate)).astype(np.float32)


def _stereo(mono: np.ndarray, sample_rate: int, bearing_deg: float = 0.0) -> Audio:
    pcm = (np.clip(mono, -1.0, 1.0) * LEVEL * 32767).astype(np.int16)
    return pan(Audio(pcm, sample_rate), bearing_deg)


def make_earcons(sample_rate: int = 22050) -> dict[str, Audio]:
    """Every earcon by name, stereo int16 at `sample_rate`."""
    def two(a: float, b: float) -> np.ndarray:
        return np.concatenate([_tone(a, a, 0.06, sample_rate), _tone(b, b, 0.06, sample_rate)])

    sweep = _tone(500.0, 900.0, 0.1, sample_rate)
    return {"brake": _stereo(two(660.0, 440.0), sample_rate),
            "resume": _stereo(two(440.0, 660.0), sample_rate),
            "evade": _stereo(sweep, sample_rate),
            "evade_left": _stereo(sweep, sample_rate, 60.0),
            "evade_right": _stereo(sweep, sample_rate, -60.0),
            "zone": _stereo(_tone(1000.0, 1000.0, 0.04, sample_rate), sample_rate)}
