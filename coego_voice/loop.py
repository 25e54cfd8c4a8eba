"""The voice loop: depth frame -> sentinel -> narrator -> describer / speech scheduler ->
one audio sink, with every decision written as a JSON-able record.

Speech goes through the scheduler (priority queue, time to live, barge-in only by the more
urgent); earcons are mixed over it at once. What the sink reports (an utterance ended, or
was cut) goes back to the scheduler on every `poll`, so the records hold the timeline a
listener heard: `speak` (started), `speech_end` (how: ended, cut or stalled; `played_s`),
`speech_dropped` (never started, and why) and `earcon`.

One thread owns the loop (`step`, `poll`, `on_arbiter`); the describer runs on a single
worker thread, so at most one request is in flight and a hung model cannot stall the loop:
past its timeout the loop speaks the geometric sentence and keeps going. Bad frames and
failing speech are logged and counted, never raised.

Example:
    >>> loop = VoiceLoop.for_tests()
    >>> loop.step_array(np.zeros((480, 848), np.uint16), K_D435, stamp=0.0)[0]["event"]
    'frame'
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from coego_nav.depth import ColorFrame, DepthFrame, DepthFrameError
from coego_nav.geometry import Intrinsics
from coego_nav.messages import CoverageEvent, FormationEvent
from coego_nav.raycast import K_D435  # noqa: F401 - used by the docstring example
from coego_voice.audio import Audio, AudioSink, NullSink, WavFileSink, pan
from coego_voice.config import VoiceConfig
from coego_voice.earcons import make_earcons
from coego_voice.messages import (
    BlindEvent, ClearEvent, Description, HazardEvent, MotionEvent, PhoneHazardEvent,
    SightRestoredEvent, Utterance, height_band,
)
from coego_voice.narrator import Drop, Narrator, RequestDescription, Speak
from coego_voice.phrasing import urgent_cache_keys
from coego_voice.prompts import Prompt, load_prompt
from coego_voice.scheduler import MAX_TEXT, Dropped, Ended, SpeechScheduler, Start
from coego_voice.sentinel import Sentinel
from coego_voice.tts import FakeSynthesizer, Synthesizer, TTSError
from coego_voice.vlm.base import Describer, GeometricDescriber

log = logging.getLogger(__name__)


class VoiceLoop:
    """Wires the stages together; `records` collects what happened, for logs and tests."""

    def __init__(self, config: VoiceConfig, describer: Describer, synthesizer: Synthesizer,
                 sink: AudioSink, clock: Callable[[], float] = time.monotonic,
                 prompt: Prompt | None = None, sync_describe: bool = False):
        self.config = config
        self.clock = clock
        self.sentinel = Sentinel(config.sentinel, config.mount.to_mount())
        self.narrator = Narrator(config.narration, config.sentinel, clock=clock,
                                 user_height=config.nav.user.height)
        self.describer = describer
        self.geometric = GeometricDescriber()
        self.synth = synthesizer
        self.sink = sink
        self.prompt = prompt or load_prompt(config.vlm.prompt)
        self.sync_describe = sync_describe
        self.scheduler = SpeechScheduler(clock, self.narrator.still_holds,
                                         gap_s=config.narration.gap_s)
        self.earcons = make_earcons()
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="coego-vlm")
        self._job: tuple[Future, RequestDescription, float] | None = None
        self._colors: deque[ColorFrame] = deque(maxlen=30)
        self._bad_frames = 0
        self.records: list[dict] = []
        self.counters = {"frames": 0, "bad_frames": 0, "spoken": 0, "dropped": 0,
                         "tts_failures": 0, "describer_failures": 0, "words": 0,
                         "earcons": 0, "speech_cut": 0, "speech_dropped": 0,
                         "sink_failures": 0}
        self.cache: dict[str, Audio] = {}
        self._build_cache()

    @classmethod
    def for_tests(cls, config: VoiceConfig | None = None, **kwargs) -> VoiceLoop:
        """Fakes everywhere: geometric describer, tone synthesizer, null sink."""
        from coego_voice.config import load_config

        config = config or load_config(None)
        kwargs.setdefault("describer", GeometricDescriber())
        kwargs.setdefault("synthesizer", FakeSynthesizer(rate_wpm=config.audio.voice_rate_wpm))
        if "sink" not in kwargs:
            kwargs["sink"] = NullSink(clock=kwargs.get("clock") or time.monotonic)
        return cls(config, **kwargs)

    def _build_cache(self) -> None:
        """Synthesize every urgent cue at start-up so the fast path is a lookup."""
        for key, text in urgent_cache_keys().items():
            try:
                self.cache[key] = self.synth.synthesize(text)
            except TTSError as exc:
                log.error("could not pre-synthesize %r: %s", text, exc)
                self.counters["tts_failures"] += 1

    # -- inputs -------------------------------------------------------------------------------
    def push_color(self, frame: ColorFrame) -> None:
        """Keep recent colour frames to match against the triggering depth frame."""
        self._colors.append(frame)

    def step_array(self, depth, intrinsics: Intrinsics, stamp: float,
                   depth_scale: float = 0.001) -> list[dict]:
        """Validate a raw depth array and step; a bad array is logged and counted, and enough
        of them in a row make the loop blind (the user is told)."""
        try:
            frame = DepthFrame.from_array(depth, intrinsics, stamp, depth_scale=depth_scale)
        except DepthFrameError as exc:
            return self._bad_frame(stamp, str(exc))
        return self.step(frame)

    def step(self, frame: DepthFrame) -> list[dict]:
        """Process one depth frame; returns the records it produced."""
        start = len(self.records)
        t0 = time.perf_counter()
        self.counters["frames"] += 1
        self._bad_frames = 0
        reading, events = self.sentinel.process(frame)
        sentinel_ms = (time.perf_counter() - t0) * 1e3
        self._record(frame.stamp, "frame", valid_fraction=round(reading.valid_fraction, 3),
                     distance_m=None if reading.distance is None else round(reading.distance, 3),
                     sentinel_ms=round(sentinel_ms, 3))
        for event in events:
            self._record_event(event)
            self._act(self.narrator.handle(event), t0)
        self.poll()
        return self.records[start:]

    def end_scene(self, stamp: float) -> list[dict]:
        """The scene is over (replayed stills): clear the sentinel and what depends on it."""
        start = len(self.records)
        for event in self.sentinel.reset(stamp):
            self._record_event(event)
            self._act(self.narrator.handle(event), time.perf_counter())
        return self.records[start:]

    def on_arbiter(self, event) -> list[dict]:
        """The nav side's hook (`ArbiterEvent`, `CoverageEvent`, `FormationEvent`,
        `PhoneHazardEvent`): keep speech coherent with what the robot does."""
        start = len(self.records)
        if isinstance(event, CoverageEvent):
            self._record(event.stamp, "coverage", lost=event.lost,
                         pitch_deg=round(event.pitch_deg, 1))
        elif isinstance(event, FormationEvent):
            self._record(event.stamp, "formation", single_file=event.single_file,
                         reason=event.reason)
        elif isinstance(event, PhoneHazardEvent):
            self._record(event.stamp, "phone_hazard", side=event.side, band=event.band,
                         distance_m=round(event.distance, 2))
        else:
            self._record(event.stamp, "arbiter", kind=event.kind.value, braking=event.braking,
                         reason=event.reason, side=event.side, band=event.band)
        t0 = time.perf_counter()  # event in -> cue ready, the narrator's decision included
        self._act(self.narrator.handle(event), t0)
        return self.records[start:]

    def on_motion(self, speed: float, commanded: float) -> list[dict]:
        """The robot's measured and commanded speed (a pending "resume" waits for them)."""
        start = len(self.records)
        self._act(self.narrator.handle(MotionEvent(self.clock(), speed, commanded)),
                  time.perf_counter())
        return self.records[start:]

    def record(self, stamp, event: str, **fields) -> None:
        """Add a line to the event log (other stages use it for their own decisions)."""
        self._record(stamp, event, **fields)

    def poll(self) -> None:
        """Collect a finished (or overdue) description and let time-based rules run."""
        if self._job is not None:
            future, request, started = self._job
            now = self.clock()
            timeout = self.config.vlm.timeout_s
            if future.done():
                self._job = None
                self._deliver(request, future, started)
            elif now - started > timeout:
                self._job = None  # the worker may still be stuck; it is not waited for
                self.counters["describer_failures"] += 1
                self._fallback(request, f"describer overran its {timeout:.1f} s timeout")
        self._act(self.narrator.tick(), time.perf_counter())
        try:
            events = self.sink.events()
        except Exception as exc:  # a broken device must not take the loop down
            events = []
            self._sink_failed(exc)
        self.scheduler.gap_s = self.narrator.settings.gap_s  # a run-time setting
        self._carry_out(self.scheduler.playback(events))

    def close(self) -> list[dict]:
        """Stop the describer, the sink and the synthesizer; returns the records of what
        was still playing (heard up to now)."""
        start = len(self.records)
        self._pool.shutdown(wait=False, cancel_futures=True)
        for cue in ([self.scheduler.playing] if self.scheduler.playing else []):
            now = self.clock()  # what was still playing at the end was heard that far
            self._record(now, "speech_end", token=cue.token, text=cue.utterance.text,
                         how="unfinished", played_s=round(now - (cue.started or now), 3),
                         priority=cue.utterance.priority.name.lower())
        try:
            self.sink.close()
        except Exception as exc:
            log.error("audio sink failed to close: %s", exc)
        self.synth.close()
        return self.records[start:]

    # -- actions ------------------------------------------------------------------------------
    def _act(self, actions, t0: float) -> None:
        for action in actions:
            if isinstance(action, Speak):
                self._speak(action, t0)
            elif isinstance(action, RequestDescription):
                self._request(action)
            elif isinstance(action, Drop):
                self.counters["dropped"] += 1
                self._record(self.clock(), "drop", reason=action.reason, text=action.text,
                             hazard_id=action.hazard_id)

    def _speak(self, action: Speak, t0: float) -> None:
        """Audio for the cue (an earcon, the cache or fresh TTS), then to the sink (earcons)
        or the scheduler (speech)."""
        u = action.utterance
        if u.earcon:
            self._earcon(u, t0)
            return
        audio = self.cache.get(u.cache_key) if u.cache_key else None
        cached = audio is not None
        if not isinstance(u.text, str):
            log.error("speech cue with text of type %s dropped", type(u.text).__name__)
            return
        if audio is None and u.text.strip() and len(u.text) <= MAX_TEXT:
            try:
                audio = self.synth.synthesize(u.text)
            except TTSError as exc:
                self.counters["tts_failures"] += 1
                log.error("TTS failed for %r: %s", u.text, exc)
                self._record(u.stamp, "speech_dropped", text=u.text, reason=f"TTS failed: {exc}",
                             priority=u.priority.name.lower(), error=str(exc))
                self.counters["speech_dropped"] += 1
                return
        if audio is not None and self.config.audio.pan_by_bearing and u.bearing_deg is not None:
            audio = pan(audio, u.bearing_deg)
        u.meta.update(cached=cached, audio_ready_ms=round((time.perf_counter() - t0) * 1e3, 3))
        self._carry_out(self.scheduler.submit(u, audio if audio is not None else _SILENCE))

    def _earcon(self, u: Utterance, t0: float) -> None:
        audio = self.earcons.get(u.earcon or "")
        if audio is None:
            log.error("no earcon named %r", u.earcon)
            return
        self._to_sink(lambda sink: sink.overlay(audio, label=u.text))
        self.counters["earcons"] += 1
        self._record(self.clock(), "earcon", name=u.earcon, about=u.about, action=u.action,
                     band=u.band, side=u.side, duration_s=round(audio.duration_s, 3),
                     ready_ms=round((time.perf_counter() - t0) * 1e3, 3), reason=u.reason,
                     **_points(u))

    def _carry_out(self, decisions) -> None:
        """Do what the scheduler decided, and write it down."""
        for d in decisions:
            u = d.cue.utterance
            if isinstance(d, Start):
                self._to_sink(lambda sink, c=d.cue: sink.play(c.audio, token=c.token,
                                                              label=c.utterance.text))
                self.counters["spoken"] += 1
                self.counters["words"] += u.words
                self._record(self.clock(), "speak", token=d.cue.token, text=u.text,
                             priority=u.priority.name.lower(), interrupt=d.cut is not None,
                             cached=u.meta.get("cached", False), hazard_id=u.hazard_id,
                             reason=u.reason, source=u.source, about=u.about, action=u.action,
                             band=u.band, side=u.side, safety=u.is_safety,
                             queued_s=round(self.clock() - d.cue.submitted, 3),
                             replay=d.cue.replays,
                             audio_ready_ms=u.meta.get("audio_ready_ms"),
                             duration_s=round(d.cue.duration_s, 3), **_points(u))
            elif isinstance(d, Ended):
                if d.how == "stalled":  # free the device for the next cue
                    self._to_sink(lambda sink: sink.stop())
                if d.how == "cut":
                    self.counters["speech_cut"] += 1
                self._record(d.t, "speech_end", token=d.cue.token, text=u.text, how=d.how,
                             played_s=round(d.played_s, 3), priority=u.priority.name.lower(),
                             safety=u.is_safety, band=u.band, side=u.side, about=u.about,
                             cut_by=None if d.by is None else d.by.name.lower(),
                             # cut, and not by a strictly more urgent cue (the sink, say)
                             cut_by_lower_or_equal=d.how == "cut" and (
                                 d.by is None or d.by <= u.priority))
            elif isinstance(d, Dropped):
                self.counters["speech_dropped"] += 1
                self._record(self.clock(), "speech_dropped", token=d.cue.token, text=u.text,
                             reason=d.reason, priority=u.priority.name.lower(),
                             safety=u.is_safety)

    def _to_sink(self, call) -> None:
        """`call(sink)`; a sink that raises is replaced by WAV files (and those, failing, by
        the null sink), and the call is made on the replacement: never raised to the loop."""
        for _ in range(3):
            try:
                call(self.sink)
                return
            except Exception as exc:  # a broken device must not take the loop down
                self._sink_failed(exc)

    def _sink_failed(self, exc: Exception) -> None:
        """The device failed: log it, and write speech to WAV files from now on (or, when
        they fail too, keep the timeline on the null sink)."""
        self.counters["sink_failures"] += 1
        if isinstance(self.sink, WavFileSink):
            log.error("WAV sink failed: %s; speech goes nowhere now", exc)
            self.sink = NullSink(keep=0, clock=self.clock)
            return
        log.error("audio sink failed: %s; writing speech to WAV files instead", exc)
        try:
            self.sink = WavFileSink(self.config.audio.wav_dir, clock=self.clock)
        except OSError as exc2:
            log.error("cannot write WAV files either: %s", exc2)
            self.sink = NullSink(keep=0, clock=self.clock)

    def _color_for(self, stamp: float) -> ColorFrame | None:
        tolerance = self.config.narration.color_tolerance_s
        best = min(self._colors, key=lambda c: abs(c.stamp - stamp), default=None)
        if best is None or abs(best.stamp - stamp) > tolerance:
            return None
        return best

    def _request(self, action: RequestDescription) -> None:
        h = action.hazard
        color = self._color_for(h.stamp)
        if color is None or not self.describer.is_model:
            reason = "no colour frame close enough" if color is None else "no model"
            self._fallback(action, reason, record_error=color is None and self.describer.is_model)
            return
        prompt = self.prompt.for_hazard(h.distance, h.side,
                                        height_band(h.height, self.config.nav.user.height))
        self._record(self.clock(), "describe", hazard_id=h.hazard_id, model=self.describer.name,
                     color_offset_ms=round((color.stamp - h.stamp) * 1e3, 1))
        started = self.clock()
        if self.sync_describe:
            future: Future = Future()
            try:
                future.set_result(self.describer.describe(color.rgb, prompt, h, action.deadline))
            except Exception as exc:
                future.set_exception(exc)
            self._deliver(action, future, started)
            return
        if self._job is not None:  # the worker is still stuck on an overdue request
            self._fallback(action, "describer busy")
            return
        self._job = (self._pool.submit(self.describer.describe, color.rgb, prompt, h,
                                       action.deadline), action, started)

    def _deliver(self, request: RequestDescription, future: Future, started: float) -> None:
        latency = self.clock() - started
        try:
            text = future.result()
        except Exception as exc:
            self.counters["describer_failures"] += 1
            log.warning("describer %s failed: %s", self.describer.name, exc)
            self._fallback(request, f"describer failed: {exc}")
            return
        self._record(self.clock(), "description", hazard_id=request.hazard.hazard_id, text=text,
                     source=self.describer.name, latency_s=round(latency, 3))
        description = Description(self.clock(), request.hazard.hazard_id, text,
                                  self.describer.name, latency)
        self._act(self.narrator.handle(description), time.perf_counter())

    def _fallback(self, request: RequestDescription, reason: str,
                  record_error: bool = True) -> None:
        h = request.hazard
        text = self.geometric.describe(None, "", h, request.deadline)
        self._record(self.clock(), "description", hazard_id=h.hazard_id, text=text,
                     source="geometric", reason=reason, error=reason if record_error else "")
        description = Description(self.clock(), h.hazard_id, text, "geometric", 0.0, reason)
        self._act(self.narrator.handle(description), time.perf_counter())

    # -- records ------------------------------------------------------------------------------
    def _bad_frame(self, stamp: float, error: str) -> list[dict]:
        start = len(self.records)
        self.counters["bad_frames"] += 1
        self._bad_frames += 1
        log.warning("bad depth frame: %s", error)
        self._record(stamp if isinstance(stamp, (int, float)) else None, "bad_frame", error=error)
        if self._bad_frames == self.config.sentinel.blind_frames:
            event = BlindEvent(self.clock(), 0.0, f"bad depth frames: {error}")
            self._record_event(event)
            self._act(self.narrator.handle(event), time.perf_counter())
        self.poll()
        return self.records[start:]

    def _record_event(self, event) -> None:
        if isinstance(event, HazardEvent):
            self._record(event.stamp, "trigger" if event.onset else "hazard", **event.to_json())
        elif isinstance(event, ClearEvent):
            self._record(event.stamp, "clear", hazard_id=event.hazard_id)
        elif isinstance(event, BlindEvent):
            self._record(event.stamp, "blind", valid_fraction=round(event.valid_fraction, 3),
                         reason=event.reason)
        elif isinstance(event, SightRestoredEvent):
            self._record(event.stamp, "sight_restored")

    def _record(self, stamp, event: str, **fields) -> None:
        self.records.append({"t": None if stamp is None else round(float(stamp), 4),
                             "event": event, **fields})


_SILENCE = Audio(np.zeros(0, np.int16), 22050)  # no audio: the scheduler rejects it, logged


def _points(u: Utterance) -> dict:
    """Where the hazard of a warning was, for the study's listener and metrics."""
    return {k: [round(float(v), 3) for v in u.meta[k]] for k in ("point_base", "point_user")
            if u.meta.get(k) is not None}
