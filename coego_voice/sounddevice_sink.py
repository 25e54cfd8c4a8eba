"""The real speaker: one persistent PortAudio output stream, fed block by block by a callback.

`SoundDeviceSink` keeps one `sounddevice.OutputStream` open for its whole life and mixes, in
the stream's callback, the current utterance, the tail of the one it cut and any earcons. That
is what a barge-in needs and `sd.play` cannot give: `sd.play` stops whatever plays, so it can
neither fade the old utterance under the new one nor mix a cue over speech. Here `play` hands
the audio over under a lock held for microseconds and returns; the next block the device pulls
starts the new utterance at its first sample, with the old one fading out under it over
`FADE_S` (so a barge-in is heard about one block, 11.6 ms at 256 frames / 22050 Hz, after the
call, plus the device's own output latency). `events()` reports what `ended` (its last sample
went into a block) or was `cut`, stamped with the sink's clock read in the callback: the speech
scheduler learns when speech really ended from the device, never from a guess.

Nothing here waits on the device: a stream that stalls never stalls `play`, `overlay`, `stop`
or `events` (the scheduler times out an utterance whose end never comes), and the callback
never raises (an error is counted in `errors` and that block is silence). Audio is converted
before it is handed over, in the caller's thread: int16 scaled to float32 in [-1, 1), mono
copied to every channel, resampled linearly to the stream's rate.

`stream_factory` replaces `sd.OutputStream` (sounddevice is then not imported at all): tests
fake the stream at the PortAudio boundary and pull blocks themselves, and `PacedStream` pulls
them at real time on a machine with no audio device, for benchmarks (`on_block` tells when a
submitted utterance's first sample went into the stream).

Example:
    >>> class Stream:  # the PortAudio boundary: the device pulls blocks through `callback`
    ...     def __init__(self, callback, **kwargs): self.callback = callback
    ...     def start(self): pass
    ...     def stop(self): pass
    ...     def close(self): pass
    >>> t = [0.0]
    >>> sink = SoundDeviceSink(blocksize=256, clock=lambda: t[0], stream_factory=Stream)
    >>> sink.play(Audio(np.full(300, 16384, np.int16), 22050), token=1)
    >>> block = np.zeros((256, 2), np.float32)
    >>> sink.stream.callback(block, 256, None, None)
    >>> float(block[0, 0]), float(block[0, 1])
    (0.5, 0.5)
    >>> t[0] = 0.0116
    >>> sink.stream.callback(block, 256, None, None)
    >>> [(e.token, e.kind, e.t, round(e.played_s, 4)) for e in sink.events()]
    [(1, 'ended', 0.0116, 0.0136)]
    >>> sink.close()
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from coego_voice.audio import FADE_S, Audio, AudioSink, AudioUnavailable, PlaybackEvent, fade_out

log = logging.getLogger(__name__)

MAX_CUES = 16  # earcons mixed at once (and waiting for the next block); the oldest go first
MAX_EVENTS = 4096  # events kept unread; a sink nobody asks forgets the oldest


class OutputStream(Protocol):
    """What the sink needs of a stream: PortAudio's `OutputStream`, a fake, `PacedStream`.
    Once started it calls `callback(outdata, frames, time_info, status)` for every block."""

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def close(self) -> None: ...


class _Voice:
    """Audio handed to the callback: float32 (n, channels) at the stream's rate, and how much
    of it went out (an utterance, a cut one's fading tail, or a cue)."""

    __slots__ = ("token", "samples", "pos")

    def __init__(self, token: int, samples: np.ndarray):
        self.token = token
        self.samples = samples
        self.pos = 0


def to_stream_samples(audio: Audio, sample_rate: int, channels: int) -> np.ndarray:
    """`audio` as the stream plays it: float32 (n, channels) at `sample_rate`. int16 is scaled
    by 1/32768, float samples are taken as already in [-1, 1]; mono goes to every channel,
    stereo to one channel is averaged; another rate is resampled by linear interpolation,
    keeping the duration to the nearest sample. Raises ValueError on what is not PCM audio."""
    x = np.asarray(audio.samples)
    rate = int(audio.sample_rate)
    if rate <= 0:
        raise ValueError(f"sample rate must be positive, got {audio.sample_rate!r}")
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] not in (1, 2):
        raise ValueError(f"samples must be (n,) or (n, 2), got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        y = x.astype(np.float32) * np.float32(1.0 / 32768.0)
    elif np.issubdtype(x.dtype, np.floating):
        y = np.nan_to_num(x.astype(np.float32), nan=0.0, posinf=1.0, neginf=-1.0)
    else:
        raise ValueError(f"samples must be int16 PCM, got dtype {x.dtype}")
    if rate != sample_rate and len(y):
        n_out = int(round(len(y) * sample_rate / rate))
        at = np.arange(n_out, dtype=np.float64) * (rate / sample_rate)
        src = np.arange(len(y), dtype=np.float64)
        y = np.stack([np.interp(at, src, y[:, c]) for c in range(y.shape[1])], axis=1)
    if y.shape[1] != channels:
        if y.shape[1] == 1:
            y = np.repeat(y, channels, axis=1)
        elif channels == 1:
            y = y.mean(axis=1, keepdims=True)
        else:
            wide = np.zeros((len(y), channels), np.float32)
            wide[:, :2] = y
            y = wide
    return np.ascontiguousarray(np.clip(y, -1.0, 1.0), dtype=np.float32)


def _mix(out: np.ndarray, voice: _Voice) -> bool:
    """Add the next `len(out)` frames of `voice` into `out`; True while some of it is left."""
    chunk = voice.samples[voice.pos:voice.pos + len(out)]
    out[:len(chunk)] += chunk
    voice.pos += len(chunk)
    return voice.pos < len(voice.samples)


class SoundDeviceSink(AudioSink):
    """Plays through one persistent output stream (PortAudio's default output device, or what
    `stream_factory(**kwargs)` returns, given the `sd.OutputStream` keyword arguments).

    Raises `AudioUnavailable` when sounddevice or PortAudio cannot be loaded, when there is no
    output device, or when the stream cannot be opened. `errors` counts what went wrong in the
    callback (each such block was silence) or could not be converted to audio; `xruns` counts
    blocks the device flagged (underflows). `on_block(tokens_started, t)`, when set, is called
    from the callback after every block with the tokens whose first sample is in that block
    (usually none) and the clock's time: a benchmark's hook, nothing in the product needs it.
    """

    name = "sounddevice"

    def __init__(self, sample_rate: int = 22050, channels: int = 2, blocksize: int = 256,
                 clock: Callable[[], float] = time.monotonic,
                 stream_factory: Callable[..., OutputStream] | None = None):
        self.sample_rate = int(sample_rate)
        self.channels = int(channels)
        self.blocksize = int(blocksize)
        self.clock = clock
        self.errors = 0
        self.xruns = 0
        self.on_block: Callable[[list[int], float], None] | None = None
        self._lock = threading.Lock()
        # Handed over under the lock, taken by the callback at its next block.
        self._pending: _Voice | None = None
        self._stop_requested = False
        self._pending_cues: deque[np.ndarray] = deque(maxlen=MAX_CUES)
        self._events: deque[PlaybackEvent] = deque(maxlen=MAX_EVENTS)
        self._closed = False
        # Owned by the callback (and by `close`, once the stream has stopped).
        self._current: _Voice | None = None
        self._fades: list[_Voice] = []  # the tails of cut utterances, fading out
        self._cues: deque[_Voice] = deque(maxlen=MAX_CUES)
        kwargs = dict(samplerate=self.sample_rate, channels=self.channels, dtype="float32",
                      blocksize=self.blocksize, callback=self._callback, latency="low")
        if stream_factory is None:
            self.stream: OutputStream = _open_device_stream(kwargs)
        else:
            self.stream = stream_factory(**kwargs)
            self.stream.start()

    # -- the caller's side: never waits on the device ---------------------------------------

    def play(self, audio: Audio, token: int = 0, label: str = "") -> None:
        """Start `audio` at the next block; what plays fades out under it (reported `cut`).
        An utterance handed over but not yet started is dropped, reported `cut` after 0 s at
        once (on the clock read here); so is audio that cannot be converted, which is counted
        in `errors` and still cuts what plays."""
        try:
            samples: np.ndarray | None = to_stream_samples(audio, self.sample_rate,
                                                           self.channels)
            problem = None
        except Exception as exc:  # a malformed Audio must not take the caller down
            samples, problem = None, exc
        now = self.clock()
        with self._lock:
            if self._closed:
                self._events.append(PlaybackEvent(token, "cut", now, 0.0))
                return
            if self._pending is not None:
                self._events.append(PlaybackEvent(self._pending.token, "cut", now, 0.0))
                self._pending = None
            if samples is None:
                self.errors += 1
                self._stop_requested = True
                self._events.append(PlaybackEvent(token, "cut", now, 0.0))
            else:
                self._pending = _Voice(token, samples)
        if problem is not None:
            log.warning("cannot play %r (token %s): %s", label, token, problem)

    def overlay(self, audio: Audio, label: str = "") -> None:
        """Mix a short cue (an earcon, up to about 150 ms) over whatever plays, from the next
        block; cues sum with each other and with speech, clipped to full scale."""
        try:
            samples = to_stream_samples(audio, self.sample_rate, self.channels)
        except Exception as exc:
            with self._lock:
                self.errors += 1
            log.warning("cannot play the cue %r: %s", label, exc)
            return
        with self._lock:
            if not self._closed:
                self._pending_cues.append(samples)

    def stop(self) -> None:
        """Fade out the current utterance at the next block (reported `cut`); one handed over
        but not yet started is dropped (reported `cut` after 0 s, at once)."""
        now = self.clock()
        with self._lock:
            if self._pending is not None:
                self._events.append(PlaybackEvent(self._pending.token, "cut", now, 0.0))
                self._pending = None
            self._stop_requested = True

    def events(self) -> list[PlaybackEvent]:
        """Ends and cuts since the last call, in the order they were reported."""
        with self._lock:
            out = list(self._events)
            self._events.clear()
        return out

    @property
    def busy(self) -> bool:
        """Whether an utterance is playing or waiting for its first block."""
        return self._pending is not None or self._current is not None

    def close(self) -> None:
        """Stop and close the stream (idempotent). What was still playing or waiting is
        reported `cut` after what of it went to the device."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        for step in (self.stream.stop, self.stream.close):
            try:
                step()
            except Exception as exc:  # the device is going away anyway
                log.warning("closing the audio stream: %s", exc)
        now = self.clock()
        with self._lock:
            if self._pending is not None:
                self._events.append(PlaybackEvent(self._pending.token, "cut", now, 0.0))
                self._pending = None
            if self._current is not None:
                played = self._current.pos / self.sample_rate
                self._events.append(PlaybackEvent(self._current.token, "cut", now, played))
                self._current = None
            self._fades.clear()
            self._cues.clear()
            self._pending_cues.clear()

    # -- the device's side: the stream's callback ---------------------------------------------

    def _callback(self, outdata: np.ndarray, frames: int, time_info: Any, status: Any) -> None:
        """PortAudio's callback: fill `outdata` (frames, channels) with the next block. Never
        raises: on any error that block is silence and `errors` counts it."""
        started: list[int] = []
        try:
            if status:
                self.xruns += 1
            t = self.clock()
            outdata[:] = self._render(len(outdata), t, started)
        except Exception:
            self.errors += 1
            try:
                outdata.fill(0)
            except Exception:
                pass
            return
        hook = self.on_block
        if hook is not None:
            try:
                hook(started, t)
            except Exception:
                self.errors += 1

    def _render(self, n: int, t: float, started: list[int]) -> np.ndarray:
        """The next `n` frames: the current utterance, fading tails and cues, summed and
        clipped. Takes what was handed over since the last block and reports ends and cuts."""
        with self._lock:
            new, self._pending = self._pending, None
            stop, self._stop_requested = self._stop_requested, False
            cues = list(self._pending_cues)
            self._pending_cues.clear()
        rate = self.sample_rate
        events: list[PlaybackEvent] = []
        current = self._current
        if current is not None and (stop or new is not None):
            tail = fade_out(current.samples[current.pos:], rate, FADE_S)
            self._fades.append(_Voice(current.token, tail))
            events.append(PlaybackEvent(current.token, "cut", t,
                                        (current.pos + len(tail)) / rate))
            current = self._current = None
        if new is not None:
            current = self._current = new
            started.append(new.token)
        self._cues.extend(_Voice(-1, cue) for cue in cues)
        out = np.zeros((n, self.channels), np.float32)
        if current is not None:
            if not _mix(out, current):
                duration = len(current.samples) / rate
                events.append(PlaybackEvent(current.token, "ended", t, duration))
                self._current = None
        if self._fades:
            self._fades = [f for f in self._fades if _mix(out, f)]
        if self._cues:
            self._cues = deque((c for c in self._cues if _mix(out, c)), maxlen=MAX_CUES)
        np.clip(out, -1.0, 1.0, out=out)
        if events:
            with self._lock:
                self._events.extend(events)
        return out


def _open_device_stream(kwargs: dict) -> OutputStream:
    """Open and start PortAudio's default output; AudioUnavailable when there is none."""
    try:
        import sounddevice as sd
    except (ImportError, OSError) as exc:  # OSError: the PortAudio library is missing
        raise AudioUnavailable(f"sounddevice unavailable: {exc}") from exc
    try:
        device = sd.query_devices(kind="output")
    except Exception as exc:
        raise AudioUnavailable(f"no audio output device: {exc}") from exc
    try:
        stream = sd.OutputStream(**kwargs)
    except Exception as exc:
        raise AudioUnavailable(f"cannot open the audio output: {exc}") from exc
    try:
        stream.start()
    except Exception as exc:
        stream.close()
        raise AudioUnavailable(f"cannot start the audio output: {exc}") from exc
    name = device.get("name", "?") if isinstance(device, dict) else "?"
    latency = getattr(stream, "latency", float("nan"))
    log.info("audio out: %s, %d Hz, %d-frame blocks, output latency %.1f ms", name,
             kwargs["samplerate"], kwargs["blocksize"], 1e3 * latency)
    return stream


class PacedStream:
    """A stand-in for PortAudio's output stream where there is no audio device (benchmarks):
    once started, a daemon thread calls `callback(outdata, blocksize, None, None)` every
    `blocksize / samplerate` seconds on `time.perf_counter`, as a device pulls blocks, and keeps
    the last `keep_s` seconds of what it was given (`recorded()`). Falling more than a few
    blocks behind (a busy machine) it skips ahead, as a device underflows, rather than pulling
    a burst. A callback that raises stops it (`error` holds the exception), as in sounddevice.
    Takes `sd.OutputStream`'s keyword arguments and ignores those it has no use for."""

    def __init__(self, samplerate: float, channels: int, blocksize: int,
                 callback: Callable[[np.ndarray, int, Any, Any], None],
                 dtype: str = "float32", keep_s: float = 5.0, **ignored: Any):
        if int(blocksize) <= 0:
            raise ValueError("PacedStream needs a fixed blocksize > 0")
        self.samplerate = float(samplerate)
        self.channels = int(channels)
        self.blocksize = int(blocksize)
        self.callback = callback
        self.dtype = np.dtype(dtype)
        self.blocks = 0  # blocks pulled so far
        self.error: BaseException | None = None
        self._ring = np.zeros((max(self.blocksize, int(keep_s * self.samplerate)),
                               self.channels), np.float32)
        self._write = 0
        self._filled = 0
        self._lock = threading.Lock()
        self._quit = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def active(self) -> bool:
        """Whether the thread is pulling blocks."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start pulling blocks (the first one at once)."""
        if self.active:
            return
        self._quit.clear()
        self._thread = threading.Thread(target=self._run, name="paced-stream", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop pulling blocks; returns once the thread has finished its block."""
        self._quit.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)

    def close(self) -> None:
        """Same as `stop` (there is nothing else to release)."""
        self.stop()

    def recorded(self) -> np.ndarray:
        """The last `keep_s` seconds the callback wrote, oldest first: float32 (n, channels)."""
        with self._lock:
            if self._filled < len(self._ring):
                return self._ring[:self._filled].copy()
            return np.concatenate([self._ring[self._write:], self._ring[:self._write]])

    def _run(self) -> None:
        period = self.blocksize / self.samplerate
        block = np.zeros((self.blocksize, self.channels), self.dtype)
        due = time.perf_counter()
        while not self._quit.is_set():
            block.fill(0)
            try:
                self.callback(block, self.blocksize, None, None)
            except BaseException as exc:
                self.error = exc
                return
            self._keep(block)
            self.blocks += 1
            due += period
            delay = due - time.perf_counter()
            if delay > 0:
                self._quit.wait(delay)
            elif delay < -4 * period:
                due = time.perf_counter()

    def _keep(self, block: np.ndarray) -> None:
        x = block.astype(np.float32)
        if self.dtype == np.int16:
            x *= np.float32(1.0 / 32768.0)
        size = len(self._ring)
        with self._lock:
            end = self._write + len(x)
            if end <= size:
                self._ring[self._write:end] = x
            else:
                split = size - self._write
                self._ring[self._write:] = x[:split]
                self._ring[:end - size] = x[split:]
            self._write = end % size
            self._filled = min(size, self._filled + len(x))
