"""The speech scheduler: one voice, a priority queue, barge-in only by the more urgent.

Between the narrator (what to say) and the audio sink (the speaker). A pure state machine
with an injected clock; the loop carries out its decisions and feeds it what the sink
reports, so the timeline it keeps is the speaker's, not a guess.

- A cue starts at once when nothing plays (after a `gap_s` pause since the last one, which
  safety cues skip), or cuts what plays when it is strictly more urgent (the sink fades the
  cut one out). Equal or lower priority waits its turn: highest priority first, then oldest.
- A queued cue has a time to live (`Utterance.ttl_s`) and is checked with `validity` just
  before it starts: a warning of a hazard that is gone, passed or superseded is dropped, with
  the reason. A newer cue with the same key replaces a queued one.
- A safety cue cut by a more urgent one is queued again, once, and said afterwards if it
  still holds.
- An utterance whose end the sink never reports (a stalled device) is ended after its
  duration plus `stall_s`, and counted: the queue goes on.

Example:
    >>> t = [0.0]
    >>> s = SpeechScheduler(clock=lambda: t[0])
    >>> tone = Audio(np.zeros(22050, np.int16), 22050)   # one second
    >>> chair = Utterance(0.0, "Chair ahead.", Priority.DESCRIPTION)
    >>> [type(d).__name__ for d in s.submit(chair, tone)]
    ['Start']
    >>> [type(d).__name__ for d in s.submit(Utterance(0.0, "Stop.", Priority.URGENT), tone)]
    ['Ended', 'Start']
"""

from __future__ import annotations

import itertools
import logging
import math
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np  # noqa: F401 - used by the docstring example

from coego_voice.audio import Audio, PlaybackEvent
from coego_voice.messages import Priority, Utterance

log = logging.getLogger(__name__)

MAX_TEXT = 200  # characters: a cue longer than this is not a cue
MAX_REPLAYS = 1  # a cut safety cue is said again at most this many times
MAX_QUEUE = 16  # cues waiting; beyond, the least urgent and oldest is dropped
MAX_TTL_S = 30.0


@dataclass
class Cue:
    """A scheduled utterance with its audio; `token` names it to the sink."""

    token: int
    utterance: Utterance
    audio: Audio
    submitted: float
    started: float | None = None
    replays: int = 0
    order: float | None = None  # its place in the queue: a cut cue said again keeps its own

    def __post_init__(self) -> None:
        if self.order is None:
            self.order = self.submitted

    @property
    def duration_s(self) -> float:
        return self.audio.duration_s


@dataclass(frozen=True)
class Start:
    """Play `cue` now; `cut` is the cue it barges in on (the sink fades it out)."""

    cue: Cue
    cut: Cue | None = None


@dataclass(frozen=True)
class Ended:
    """`cue` stopped sounding at `t` after `played_s`: `how` is ended, cut or stalled;
    `by` is the priority that cut it."""

    cue: Cue
    t: float
    played_s: float
    how: str
    by: Priority | None = None

    @property
    def heard(self) -> bool:
        """Heard whole: only then can a listener act on it."""
        return self.how == "ended"


@dataclass(frozen=True)
class Dropped:
    """`cue` will not be said, and why (for the log)."""

    cue: Cue
    reason: str


Decision = Start | Ended | Dropped


def _always_valid(utterance: Utterance) -> str | None:
    return None


def _ttl(ttl_s) -> float:
    """A cue's time to live, made sane: a NaN, infinite or absurd one must not keep it
    queued forever."""
    if not isinstance(ttl_s, (int, float)) or not math.isfinite(ttl_s) or ttl_s <= 0:
        return 3.0
    return min(float(ttl_s), MAX_TTL_S)


@dataclass
class SchedulerCounters:
    started: int = 0
    ended: int = 0
    cut: int = 0
    dropped: int = 0
    stalled: int = 0
    replayed: int = 0
    rejected: int = 0
    by_reason: dict = field(default_factory=dict)


class SpeechScheduler:
    """One speaker's queue. Not thread-safe: the voice loop owns it."""

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 validity: Callable[[Utterance], str | None] = _always_valid,
                 gap_s: float = 0.25, stall_s: float = 2.0):
        self.clock = clock
        self.validity = validity
        self.gap_s = gap_s
        self.stall_s = stall_s
        self.playing: Cue | None = None
        self.queue: list[Cue] = []
        self.counters = SchedulerCounters()
        self._last_end = -float("inf")
        self._tokens = itertools.count(1)

    # -- inputs -------------------------------------------------------------------------------
    def submit(self, utterance: Utterance, audio: Audio) -> list[Decision]:
        """A new cue from the narrator: start it, barge in with it, or queue it."""
        now = self.clock()
        cue = Cue(next(self._tokens), utterance, audio, now)
        problem = self._malformed(utterance, audio)
        if problem:
            log.error("speech cue rejected: %s (%s)", problem, repr(utterance.text)[:60])
            self.counters.rejected += 1
            return [self._drop(cue, problem)]
        out: list[Decision] = []
        playing = self.playing
        if playing is not None and playing.utterance.key == utterance.key \
                and playing.utterance.text == utterance.text \
                and playing.utterance.priority >= utterance.priority:
            return [self._drop(cue, "the same cue is playing")]
        for old in [c for c in self.queue if c.utterance.key == utterance.key]:
            if old.utterance.priority > utterance.priority:  # never by a less urgent one
                return [self._drop(cue, "a more urgent cue with the same key is queued")]
            self.queue.remove(old)
            out.append(self._drop(old, "replaced by a newer cue with the same key"))
        out += self._stall_check(now)
        playing = self.playing
        if playing is not None and utterance.priority > playing.utterance.priority:
            out += self._start(cue, now, cut=playing)
        else:
            self.queue.append(cue)
            if len(self.queue) > MAX_QUEUE:
                least = min(self.queue, key=lambda c: (c.utterance.priority, c.order))
                self.queue.remove(least)
                out.append(self._drop(least, "the queue is full"))
            out += self.update()
        return out

    def playback(self, events: Iterable[PlaybackEvent]) -> list[Decision]:
        """What the sink reports; the end of the playing cue frees the speaker (a cut the
        sink made itself, a device closing or bad audio, ends it too, not heard whole)."""
        out: list[Decision] = []
        now = self.clock()
        for e in events:
            playing = self.playing
            if playing is not None and e.token == playing.token and e.kind in ("ended", "cut"):
                self.playing = None
                self._last_end = min(e.t, now)
                self.counters.ended += 1
                out.append(Ended(playing, self._last_end, e.played_s, e.kind))
        return out + self.update()

    def update(self) -> list[Decision]:
        """Time passes: end a stalled cue, drop expired ones, start the next."""
        now = self.clock()
        out = self._stall_check(now)
        for cue in list(self.queue):
            ttl = _ttl(cue.utterance.ttl_s)
            if now - cue.submitted > ttl:
                self.queue.remove(cue)
                out.append(self._drop(cue, f"not started within its {ttl:g} s"))
        while self.playing is None and self.queue:
            cue = max(self.queue, key=lambda c: (c.utterance.priority, -c.order))
            if not cue.utterance.is_safety and now < self._last_end + self.gap_s:
                break  # a pause between cues; safety cues do not wait for it
            self.queue.remove(cue)
            reason = self.validity(cue.utterance)
            if reason:
                out.append(self._drop(cue, reason))
                continue
            out += self._start(cue, now)
        return out

    @property
    def busy(self) -> bool:
        return self.playing is not None

    # -- rules --------------------------------------------------------------------------------
    def _malformed(self, u: Utterance, audio: Audio) -> str:
        if not isinstance(u.text, str) or not u.text.strip():
            return "empty text"
        if len(u.text) > MAX_TEXT:
            return f"text over {MAX_TEXT} characters ({len(u.text)})"
        if not isinstance(audio, Audio) or audio.duration_s <= 0:
            return "no audio"
        return ""

    def _start(self, cue: Cue, now: float, cut: Cue | None = None) -> list[Decision]:
        out: list[Decision] = []
        if cut is not None:
            played = now - (cut.started if cut.started is not None else now)
            self.counters.cut += 1
            out.append(Ended(cut, now, played, "cut", cue.utterance.priority))
            if cut.utterance.is_safety and cut.replays < MAX_REPLAYS:
                self.counters.replayed += 1
                self.queue.append(replace(cut, token=next(self._tokens), submitted=now,
                                          started=None, replays=cut.replays + 1))
        cue.started = now
        self.playing = cue
        self.counters.started += 1
        out.append(Start(cue, cut))
        return out

    def _stall_check(self, now: float) -> list[Decision]:
        playing = self.playing
        if playing is None or playing.started is None:
            return []
        if now <= playing.started + playing.duration_s + self.stall_s:
            return []
        log.error("the audio sink never reported the end of %r: ended after %.1f s",
                  playing.utterance.text[:60], now - playing.started)
        self.playing = None
        self._last_end = now
        self.counters.stalled += 1
        return [Ended(playing, now, playing.duration_s, "stalled")]

    def _drop(self, cue: Cue, reason: str) -> Dropped:
        self.counters.dropped += 1
        key = re.split(r"[:(0-9]", reason)[0].strip()  # a bounded set of reasons
        self.counters.by_reason[key] = self.counters.by_reason.get(key, 0) + 1
        return Dropped(cue, reason)
