"""The narration policy: what to say, when, and what to keep quiet about.

A small state machine with an injected clock; it speaks nothing itself. `handle(event)` takes
sentinel events, describer results, arbiter events and the phone's coverage events and
returns actions: `Speak` (with
barge-in for urgent cues), `RequestDescription` (at most one in flight) and `Drop` (a decision
not to speak, kept for the log). `tick()` releases a description held back by an urgent cue.

Example:
    >>> n = Narrator(NarrationSettings(), SentinelConfig(), clock=lambda: 0.0)
    >>> hazard = HazardEvent(0.0, 1, True, 0.5, (0.5, 0.0, 0.3), 0.0, 0.3, 0.9, 900, (0, 0))
    >>> [type(a).__name__ for a in n.handle(hazard)]
    ['Speak', 'RequestDescription']
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from coego_nav.messages import CoverageEvent, FormationEvent
from coego_voice.config import NarrationSettings, SentinelConfig
from coego_voice.messages import (
    ArbiterEvent, ArbiterEventKind, BlindEvent, ClearEvent, Description, HazardEvent, Priority,
    SightRestoredEvent, Utterance, height_band,
)
from coego_voice.phrasing import (
    STATUS_PHRASES, obstacle_label, override_text, sentence, urgent_text,
)

SPEECH_WPS = 2.9  # espeak-ng at 175 words per minute, used to estimate when speech ends
MERGE_WINDOW_S = 2.0  # the sentinel's cue and the arbiter's announcement of one hazard


@dataclass(frozen=True)
class Speak:
    """Say `utterance`; `interrupt` stops whatever is playing (barge-in)."""

    utterance: Utterance
    interrupt: bool


@dataclass(frozen=True)
class RequestDescription:
    """Ask the describer about `hazard`, answer wanted before `deadline`."""

    hazard: HazardEvent
    deadline: float


@dataclass(frozen=True)
class Drop:
    """A decision not to speak, with the reason, for the event log."""

    reason: str
    text: str = ""
    hazard_id: int | None = None


Action = Speak | RequestDescription | Drop


class Narrator:
    """Narration policy. Not thread-safe: one loop owns it."""

    def __init__(self, settings: NarrationSettings, sentinel: SentinelConfig,
                 clock: Callable[[], float] = time.monotonic, user_height: float = 1.75):
        self.settings = settings
        self.user_height = user_height  # bands are scaled to the person (config: nav.user)
        self.urgent_distance = sentinel.urgent_distance
        self.clock = clock
        self.hazard: HazardEvent | None = None  # latest geometry of the current hazard
        self.braking = False  # the robot holds an active zero
        self.override_active = False  # any override or stop (brake, evade, stale, e-stop)
        self.blind = False
        self.coverage_lost = False
        self._stale_said = False
        self._last_urgent: tuple[float, str] | None = None  # (time, side) of the urgent cue
        self._last_override: tuple[float, str] | None = None
        self._last_coverage_cue = -float("inf")
        self._urgent_for: set[int] = set()
        self._in_flight: tuple[int, float] | None = None  # (hazard_id, deadline)
        self._described: dict[int, float] = {}  # hazard_id -> distance when described
        self._spoken: dict[tuple, tuple[float, float]] = {}  # key -> (time, distance)
        self._words: deque[tuple[float, int]] = deque()
        self._playing: tuple[Priority, float] | None = None  # (priority, until)
        self._pending: tuple[Utterance, float] | None = None  # description held back
        self._last_blind_cue = -float("inf")

    def update_settings(self, **changes) -> None:
        """Change run-time settings (cooldowns, verbosity, ...), validated as at start-up."""
        values = {**self.settings.__dict__, **changes}
        self.settings = NarrationSettings(**values)

    # -- inputs -------------------------------------------------------------------------------
    def handle(self, event) -> list[Action]:
        """Feed one event; returns what to do about it."""
        if isinstance(event, HazardEvent):
            return self._on_hazard(event)
        if isinstance(event, ClearEvent):
            return self._on_clear(event)
        if isinstance(event, Description):
            return self._on_description(event)
        if isinstance(event, ArbiterEvent):
            return self._on_arbiter(event)
        if isinstance(event, BlindEvent):
            return self._on_blind(event)
        if isinstance(event, CoverageEvent):
            return self._on_coverage(event)
        if isinstance(event, FormationEvent):
            return self._on_formation(event)
        if isinstance(event, SightRestoredEvent):
            self.blind = False
            return []
        return [Drop(f"unknown event {type(event).__name__}")]

    def playback_finished(self) -> None:
        """The audio sink says the current utterance ended (earlier than estimated)."""
        self._playing = None

    def tick(self) -> list[Action]:
        """Time passes: expire the in-flight request, release a held-back description."""
        now = self.clock()
        out: list[Action] = []
        if self._in_flight and now > self._in_flight[1]:
            out.append(Drop("description deadline passed", hazard_id=self._in_flight[0]))
            self._in_flight = None
        if self._pending and not self._busy_with_urgent(now):
            utterance, deadline = self._pending
            self._pending = None
            if now > deadline:
                out.append(Drop("stale after urgent cue", utterance.text, utterance.hazard_id))
            elif self.hazard is None or self.hazard.hazard_id != utterance.hazard_id:
                out.append(Drop("hazard gone", utterance.text, utterance.hazard_id))
            else:
                out.append(self._speak(utterance, interrupt=False))
        return out

    @property
    def description_in_flight(self) -> bool:
        return self._in_flight is not None

    # -- rules --------------------------------------------------------------------------------
    def _band(self, hazard: HazardEvent) -> str:
        return height_band(hazard.height, self.user_height)

    def _on_hazard(self, hazard: HazardEvent) -> list[Action]:
        self.hazard = hazard
        now = self.clock()
        out: list[Action] = []
        band = self._band(hazard)
        if hazard.distance < self.urgent_distance and hazard.hazard_id not in self._urgent_for:
            self._urgent_for.add(hazard.hazard_id)
            key = f"urgent:{hazard.side}:{band}"
            text = urgent_text(hazard.side, band)
            if self._recent(self._last_override, hazard.side, now):
                out.append(Drop("merged with the arbiter's announcement for the same hazard",
                                text, hazard.hazard_id))
            else:
                self._last_urgent = (now, hazard.side)
                out.append(self._speak(Utterance(now, text, Priority.URGENT, hazard.hazard_id,
                                                 key, hazard.bearing_deg,
                                                 reason="urgent distance"), interrupt=True))
        if self.settings.verbosity == "terse":
            return out
        described_at = self._described.get(hazard.hazard_id)
        if described_at is not None and hazard.distance >= described_at * self.settings.closer_factor:
            return out  # already described and not markedly closer
        if self._in_flight is not None:
            return out
        if described_at is None and self._in_cooldown((hazard.side, band), hazard.distance, now):
            out.append(Drop("cooldown: same side and height spoken recently",
                            hazard_id=hazard.hazard_id))
            self._described[hazard.hazard_id] = hazard.distance
            return out
        deadline = now + self.settings.description_deadline_s
        self._in_flight = (hazard.hazard_id, deadline)
        self._described[hazard.hazard_id] = hazard.distance
        out.append(RequestDescription(hazard, deadline))
        return out

    def _on_clear(self, event: ClearEvent) -> list[Action]:
        out: list[Action] = []
        if self.hazard is not None and self.hazard.hazard_id == event.hazard_id:
            self.hazard = None
        if self._in_flight and self._in_flight[0] == event.hazard_id:
            self._in_flight = None  # its answer, if it comes, is dropped as "hazard gone"
        if self._pending and self._pending[0].hazard_id == event.hazard_id:
            out.append(Drop("hazard gone", self._pending[0].text, event.hazard_id))
            self._pending = None
        if self.settings.speak_clear and not self.override_active and not self.blind:
            now = self.clock()
            out.append(self._speak(Utterance(now, STATUS_PHRASES["status:clear"], Priority.STATUS,
                                             cache_key="status:clear"), interrupt=False))
        elif self.settings.speak_clear:
            out.append(Drop("no 'clear' while an override or stop is active, or when blind"))
        return out

    def _on_description(self, d: Description) -> list[Action]:
        now = self.clock()
        in_flight = self._in_flight
        if in_flight and in_flight[0] == d.hazard_id:
            self._in_flight = None
        if self.hazard is None or self.hazard.hazard_id != d.hazard_id:
            return [Drop("hazard gone before the description arrived", d.text, d.hazard_id)]
        if in_flight is None or in_flight[0] != d.hazard_id:
            return [Drop("not the description in flight", d.text, d.hazard_id)]
        if now > in_flight[1]:
            return [Drop("description past its deadline", d.text, d.hazard_id)]
        h = self.hazard
        band = self._band(h)
        label = obstacle_label(d.text)
        text = sentence(d.text, h.distance, h.bearing_deg, band)
        key = (h.side, band, label)
        if self._in_cooldown(key, h.distance, now):
            return [Drop("cooldown: same hazard spoken recently", text, d.hazard_id)]
        words = len(text.split())
        if self._words_last_minute(now) + words > self.settings.max_words_per_minute:
            return [Drop("words-per-minute cap", text, d.hazard_id)]
        utterance = Utterance(now, text, Priority.DESCRIPTION, d.hazard_id,
                              bearing_deg=h.bearing_deg, reason=f"described by {d.source}",
                              meta={"label": label, "vlm_text": d.text})
        self._spoken[key] = (now, h.distance)
        self._spoken[(h.side, band)] = (now, h.distance)
        if self._busy_with_urgent(now):  # descriptions never interrupt urgent cues
            self._pending = (utterance, in_flight[1])
            return [Drop("held back behind an urgent cue", text, d.hazard_id)]
        return [self._speak(utterance, interrupt=False)]

    def _on_arbiter(self, e: ArbiterEvent) -> list[Action]:
        now = self.clock()
        kind = e.kind
        if kind in (ArbiterEventKind.OVERRIDE_ENDED, ArbiterEventKind.ESTOP_RELEASED):
            was_active = self.override_active
            self.override_active = self.braking = False
            self._stale_said = False
            if was_active:
                return [self._speak(Utterance(now, STATUS_PHRASES["status:resume"],
                                              Priority.STATUS, cache_key="status:resume",
                                              reason=kind.value), interrupt=False)]
            return []
        self.override_active = True
        if self._pending:  # the robot's state changed: a held-back description is moot
            self._pending = None
        if kind == ArbiterEventKind.OVERRIDE_STARTED:
            self.braking = e.braking
            if e.side and e.band:
                key = f"{'brake' if e.braking else 'evade'}:{e.side}:{e.band}"
                text = override_text(e.braking, e.side, e.band)
                merged = self._recent(self._last_urgent, e.side, now)
                self._last_override = (now, e.side)
                if merged:  # the sentinel already warned of this hazard: one message, not two
                    return [Drop("merged with the sentinel's warning for the same hazard", text)]
            else:
                key = "status:brake" if e.braking else "status:evade"
                text = STATUS_PHRASES[key]
        elif kind in (ArbiterEventKind.STALE_STOP, ArbiterEventKind.ROBOT_LOST):
            self.braking = True
            key = "status:stale" if kind == ArbiterEventKind.STALE_STOP else "status:robot_lost"
            text = STATUS_PHRASES[key]
            if self._stale_said:
                return [Drop("stale stop already announced", text)]
            self._stale_said = True
        else:
            self.braking, key = True, "status:estop"
            text = STATUS_PHRASES[key]
        return [self._speak(Utterance(now, text, Priority.URGENT, cache_key=key,
                                      reason=e.reason or kind.value), interrupt=True)]

    def _on_coverage(self, e: CoverageEvent) -> list[Action]:
        if not e.lost:
            self.coverage_lost = False
            return []
        if self.coverage_lost:
            return []
        self.coverage_lost = True
        now = self.clock()
        if now - self._last_coverage_cue < self.settings.blind_cooldown_s:
            return [Drop("coverage cue in cooldown")]
        self._last_coverage_cue = now
        return [self._speak(Utterance(now, STATUS_PHRASES["status:coverage"], Priority.STATUS,
                                      cache_key="status:coverage",
                                      reason=f"phone pitch {e.pitch_deg:.0f} degrees"),
                            interrupt=False)]

    def _on_formation(self, e: FormationEvent) -> list[Action]:
        """An instruction the user must follow for the pair to go on: always said, after
        whatever urgent cue is playing."""
        key = "status:single_file" if e.single_file else "status:side_by_side"
        return [self._speak(Utterance(self.clock(), STATUS_PHRASES[key], Priority.STATUS,
                                      cache_key=key, reason=e.reason), interrupt=False)]

    def _recent(self, last: tuple[float, str] | None, side: str, now: float) -> bool:
        return last is not None and last[1] == side and now - last[0] <= MERGE_WINDOW_S

    def _on_blind(self, e: BlindEvent) -> list[Action]:
        self.blind = True
        now = self.clock()
        if now - self._last_blind_cue < self.settings.blind_cooldown_s:
            return [Drop("blind cue in cooldown")]
        self._last_blind_cue = now
        return [self._speak(Utterance(now, STATUS_PHRASES["status:blind"], Priority.STATUS,
                                      cache_key="status:blind", reason=e.reason), interrupt=True)]

    # -- bookkeeping --------------------------------------------------------------------------
    def _in_cooldown(self, key: tuple, distance: float, now: float) -> bool:
        last = self._spoken.get(key)
        if last is None or now - last[0] >= self.settings.cooldown_s:
            return False
        return distance >= last[1] * self.settings.closer_factor  # markedly closer: say again

    def _words_last_minute(self, now: float) -> int:
        while self._words and now - self._words[0][0] > 60.0:
            self._words.popleft()
        return sum(n for _, n in self._words)

    def _busy_with_urgent(self, now: float) -> bool:
        return (self._playing is not None and self._playing[0] >= Priority.STATUS
                and now < self._playing[1])

    def _speak(self, utterance: Utterance, interrupt: bool) -> Speak:
        now = self.clock()
        if utterance.priority == Priority.DESCRIPTION:
            self._words.append((now, utterance.words))
        self._playing = (utterance.priority, now + utterance.words / SPEECH_WPS + 0.2)
        return Speak(utterance, interrupt)
