"""Audio out: one small interface, three sinks (sounddevice, WAV files, null), and panning.

`sd.play` is non-blocking and stops what was playing, which gives barge-in for free. A machine
with no audio device (headless) raises `PortAudioError`; `make_sink("auto")` then falls back to
WAV files and says so once in the log.

Example:
    >>> sink = NullSink()
    >>> sink.play(Audio(np.zeros(2205, np.int16), 22050), label="test")
    >>> sink.played[0][0]
    'test'
"""

from __future__ import annotations

import logging
import math
import re
import wave
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Audio:
    """PCM audio: int16 samples, (n,) mono or (n, 2) stereo."""

    samples: np.ndarray
    sample_rate: int

    @property
    def duration_s(self) -> float:
        return len(self.samples) / float(self.sample_rate)


class AudioUnavailable(RuntimeError):
    """No audio device can be opened here."""


def pan(audio: Audio, bearing_deg: float) -> Audio:
    """Constant-power stereo panning: a hazard on the left sounds on the left.

    Bearing is REP-103 (positive = left); +-60 degrees and beyond are fully to one side.
    """
    mono = audio.samples if audio.samples.ndim == 1 else audio.samples.mean(axis=1)
    x = max(-1.0, min(1.0, -bearing_deg / 60.0))  # -1 left .. +1 right
    angle = (x + 1.0) * math.pi / 4.0
    left, right = math.cos(angle), math.sin(angle)
    stereo = np.stack([mono * left, mono * right], axis=1)
    return Audio(np.clip(stereo, -32768, 32767).astype(np.int16), audio.sample_rate)


def read_wav(path: str | Path) -> Audio:
    """Read a 16-bit PCM WAV file."""
    with wave.open(str(path), "rb") as w:
        if w.getsampwidth() != 2:
            raise ValueError(f"{path}: expected 16-bit PCM, got {8 * w.getsampwidth()}-bit")
        data = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
        if w.getnchannels() > 1:
            data = data.reshape(-1, w.getnchannels())
        return Audio(data.copy(), w.getframerate())


def write_wav(path: str | Path, audio: Audio) -> None:
    """Write 16-bit PCM WAV (mono or stereo)."""
    channels = 1 if audio.samples.ndim == 1 else audio.samples.shape[1]
    with wave.open(str(path), "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(2)
        w.setframerate(audio.sample_rate)
        w.writeframes(np.ascontiguousarray(audio.samples, dtype="<i2").tobytes())


class AudioSink:
    """Where speech goes. `play` never blocks; `stop` cuts what is playing."""

    name = "sink"

    def play(self, audio: Audio, label: str = "") -> None:
        raise NotImplementedError

    def stop(self) -> None:
        """Stop the current sound (barge-in)."""

    def close(self) -> None:
        """Release the device."""


class NullSink(AudioSink):
    """Keeps the last `keep` things it was asked to play, for tests (bounded: a daemon may
    run on it for hours)."""

    name = "null"

    def __init__(self, keep: int = 100):
        self.played: deque[tuple[str, Audio]] = deque(maxlen=keep)
        self.stops = 0

    def play(self, audio: Audio, label: str = "") -> None:
        self.played.append((label, audio))

    def stop(self) -> None:
        self.stops += 1


class WavFileSink(AudioSink):
    """Writes each utterance to `<dir>/<n>_<label>.wav`: headless machines and replays."""

    name = "wav"

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.count = 0
        self.files: deque[Path] = deque(maxlen=100)  # the latest, not every file ever written

    def play(self, audio: Audio, label: str = "") -> None:
        self.count += 1
        slug = re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")[:40] or "speech"
        path = self.directory / f"{self.count:04d}_{slug}.wav"
        write_wav(path, audio)
        self.files.append(path)


class SoundDeviceSink(AudioSink):
    """Plays through PortAudio via sounddevice, non-blocking and interruptible."""

    name = "sounddevice"

    def __init__(self):
        try:
            import sounddevice as sd
        except (ImportError, OSError) as exc:  # OSError: libportaudio2 missing
            raise AudioUnavailable(f"sounddevice unavailable: {exc}") from exc
        try:
            sd.query_devices(kind="output")
        except Exception as exc:  # PortAudioError, ValueError: no output device
            raise AudioUnavailable(f"no audio output device: {exc}") from exc
        self._sd = sd

    def play(self, audio: Audio, label: str = "") -> None:
        self._sd.play(audio.samples, audio.sample_rate)  # stops what was playing

    def stop(self) -> None:
        self._sd.stop()

    def close(self) -> None:
        self._sd.stop()


def make_sink(kind: str, wav_dir: str | Path) -> AudioSink:
    """Build the configured sink; `auto` falls back to WAV files, logged once."""
    if kind == "null":
        return NullSink(keep=0)  # a daemon told to be silent keeps nothing
    if kind == "wav":
        return WavFileSink(wav_dir)
    try:
        return SoundDeviceSink()
    except AudioUnavailable as exc:
        if kind == "sounddevice":
            raise
        log.warning("%s; writing speech to WAV files in %s instead", exc, wav_dir)
        return WavFileSink(wav_dir)
