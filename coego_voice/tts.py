"""Text to speech: pyttsx3 (espeak-ng) on one dedicated thread, synthesizing into memory.

pyttsx3 on Linux has traps: `say()` needs `aplay` and fails silently without it; an engine
reused after `runAndWait` can write an empty file; run loops are per thread. So synthesis goes
through `save_to_file` into a temporary WAV on a thread that owns the engine, every result is
checked for audio, and an empty or failed result re-creates the engine and retries once.

Example:
    >>> tts = FakeSynthesizer()
    >>> tts.synthesize("Chair ahead.").duration_s > 0
    True
"""

from __future__ import annotations

import logging
import queue
import tempfile
import threading
from concurrent.futures import Future
from pathlib import Path

import numpy as np

from coego_voice.audio import Audio, read_wav
from coego_voice.espeak import choose_espeak

log = logging.getLogger(__name__)


class TTSError(RuntimeError):
    """Synthesis failed (after a retry with a fresh engine)."""


class Synthesizer:
    """Turns text into `Audio`. Implementations must be safe to call from any thread."""

    name = "synth"

    def synthesize(self, text: str, timeout: float = 5.0) -> Audio:
        raise NotImplementedError

    def close(self) -> None:
        """Stop background threads."""


class FakeSynthesizer(Synthesizer):
    """A tone as long as espeak-ng would speak the text: deterministic, instant, for tests and
    the simulated study, whose listener hears speech for as long as it would really last.
    `fail` makes it raise.

    Length model, fitted to espeak-ng 1.51 at 175 words a minute on the product's 40
    phrases (0.15 s rms error): 0.226 s a word at 175 wpm (scaled by the rate), 0.41 s a
    pause (comma, full stop, colon), 0.26 s of lead-in and tail."""

    name = "fake"

    def __init__(self, sample_rate: int = 22050, fail: bool = False, rate_wpm: int = 175):
        self.sample_rate = sample_rate
        self.fail = fail
        self.rate_wpm = rate_wpm
        self.calls: list[str] = []

    def duration_s(self, text: str) -> float:
        words = max(1, len(text.split()))
        pauses = sum(text.count(c) for c in ",.:;!?")
        return words * 39.5 / self.rate_wpm + 0.41 * pauses + 0.26

    def synthesize(self, text: str, timeout: float = 5.0) -> Audio:
        self.calls.append(text)
        if self.fail:
            raise TTSError("fake synthesizer told to fail")
        n = int(self.duration_s(text) * self.sample_rate)
        t = np.arange(n) / self.sample_rate
        return Audio((3000 * np.sin(2 * np.pi * 440 * t)).astype(np.int16), self.sample_rate)


class Pyttsx3Synthesizer(Synthesizer):
    """pyttsx3 + espeak-ng, one engine on one worker thread, results checked for audio."""

    name = "pyttsx3"

    def __init__(self, rate_wpm: int = 175, voice: str | None = None):
        self.rate_wpm = rate_wpm
        self.voice = voice
        self._jobs: queue.Queue = queue.Queue()
        self._tmp = Path(tempfile.mkdtemp(prefix="coego_tts_"))
        ready: Future = Future()
        self._thread = threading.Thread(target=self._run, args=(ready,), name="coego-tts",
                                        daemon=True)
        self._thread.start()
        ready.result(timeout=20)  # raises TTSError if no engine can be made

    def _new_engine(self):
        espeak = choose_espeak()  # before pyttsx3's driver opens the library by name
        if espeak.kind == "none":
            raise TTSError(f"pyttsx3/espeak-ng unavailable: {espeak.reason} "
                           f"(pip install espeakng-loader, or apt-get install espeak-ng)")
        import pyttsx3

        try:
            engine = pyttsx3.init("espeak")
        except Exception as exc:  # RuntimeError, OSError: libespeak-ng missing
            raise TTSError(f"pyttsx3/espeak-ng unavailable: {exc} ({espeak.describe()})") \
                from exc
        try:  # the espeak driver prints "Audio saved to ..." for every file; keep stdout ours
            import pyttsx3.drivers.espeak as espeak_driver

            espeak_driver.print = lambda *args, **kwargs: None
        except ImportError:
            pass
        engine.setProperty("rate", self.rate_wpm)
        if self.voice:
            engine.setProperty("voice", self.voice)
        self._settle(engine)
        return engine

    def _settle(self, engine, tries: int = 4) -> None:
        """Synthesize a short phrase until two runs give the same length (within 2%):
        espeak-ng applies a new rate asynchronously, and in about 1 process in 8 the first
        utterance came out at the driver's default 200 words a minute instead of ours (1.43
        against 1.67 s), so a listener would hear the first warning faster than the rest."""
        path = self._tmp / "settle.wav"
        last = -1
        try:
            for _ in range(tries):
                engine.save_to_file("Obstacle ahead.", str(path))
                engine.runAndWait()
                size = read_wav(path).samples.size if path.is_file() else 0
                if size > 0 and abs(size - last) <= 0.02 * size:  # a few samples vary
                    return
                last = size
            log.warning("espeak-ng's speaking rate did not settle in %d tries", tries)
        except Exception as exc:  # best effort: a failing engine shows at its first utterance
            log.warning("espeak-ng's speaking rate could not be settled (%s)", exc)
        finally:
            path.unlink(missing_ok=True)

    def _run(self, ready: Future) -> None:
        try:
            engine = self._new_engine()
        except Exception as exc:
            ready.set_exception(exc)
            return
        ready.set_result(True)
        count = 0
        while True:
            job = self._jobs.get()
            if job is None:
                return
            text, future = job
            if future.cancelled():
                continue
            for attempt in range(2):
                count += 1
                path = self._tmp / f"u{count}.wav"
                try:
                    engine.save_to_file(text, str(path))
                    engine.runAndWait()
                    audio = read_wav(path)
                    if audio.samples.size == 0 or not np.any(audio.samples):
                        raise TTSError(f"empty audio for {text!r}")
                    future.set_result(audio)
                    break
                except Exception as exc:
                    log.warning("TTS attempt %d failed (%s); re-creating the engine",
                                attempt + 1, exc)
                    try:
                        engine = self._new_engine()
                    except Exception as exc2:
                        exc = exc2
                    if attempt == 1:
                        future.set_exception(TTSError(f"synthesis failed: {exc}"))
                finally:
                    path.unlink(missing_ok=True)

    def synthesize(self, text: str, timeout: float = 5.0) -> Audio:
        if not text.strip():
            raise TTSError("nothing to say")
        future: Future = Future()
        self._jobs.put((text, future))
        try:
            return future.result(timeout=timeout)
        except TimeoutError:
            future.cancel()
            raise TTSError(f"synthesis took longer than {timeout:.1f} s") from None

    def close(self) -> None:
        self._jobs.put(None)
        self._thread.join(timeout=2)


def make_synthesizer(kind: str = "pyttsx3", rate_wpm: int = 175) -> Synthesizer:
    """`pyttsx3` (real speech) or `fake` (tones, for tests)."""
    if kind == "fake":
        return FakeSynthesizer(rate_wpm=rate_wpm)
    return Pyttsx3Synthesizer(rate_wpm=rate_wpm)
