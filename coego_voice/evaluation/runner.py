"""The evaluation run: every prompt x every model over a labelled set, one row per answer.

Each frame goes through what the robot does: the sentinel finds the hazard on the depth
(held for its debounce frames), the prompt is filled from that measured geometry, the
describer answers on the colour image, the narrator's grounding turns the answer into the
sentence that would be spoken, and the TTS says how long it takes to say. The hazard of each
frame is found once and shared by all prompts and models.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from coego_nav.depth import DepthFrame
from coego_nav.messages import height_band
from coego_voice.config import SentinelConfig
from coego_voice.evaluation.dataset import EvalFrame, EvalSet
from coego_voice.evaluation.scoring import score
from coego_voice.messages import HazardEvent
from coego_voice.phrasing import sentence
from coego_voice.prompts import Prompt
from coego_voice.sentinel import Sentinel


@dataclass(frozen=True)
class Measured:
    """What the depth camera says about a frame's hazard (None: no trigger)."""

    hazard: HazardEvent | None
    band: str = ""


def measure(frame: EvalFrame, eval_set: EvalSet, cfg: SentinelConfig) -> Measured:
    """The sentinel's hazard on this frame, as the loop would see it after its debounce."""
    sentinel = Sentinel(cfg, frame.mount)
    depth = frame.depth()
    for i in range(cfg.debounce_frames + 2):
        df = DepthFrame.from_array(depth, eval_set.intrinsics, stamp=i * 0.1)
        _, events = sentinel.process(df)
        for event in events:
            if isinstance(event, HazardEvent) and event.onset:
                return Measured(event, height_band(event.height, eval_set.user_height))
    return Measured(None)


class Progress:
    """A one-line progress bar on stderr (none when quiet)."""

    def __init__(self, total: int, quiet: bool = False, width: int = 30):
        self.total, self.quiet, self.width, self.done = max(1, total), quiet, width, 0
        self._t0 = time.monotonic()

    def step(self, what: str) -> None:
        self.done += 1
        if self.quiet:
            return
        if not sys.stderr.isatty():  # a log, not a terminal: a line per quarter
            if self.done * 4 // self.total != (self.done - 1) * 4 // self.total:
                sys.stderr.write(f"{self.done}/{self.total} answers\n")
            return
        filled = int(self.width * self.done / self.total)
        elapsed = time.monotonic() - self._t0
        eta = elapsed / self.done * (self.total - self.done)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/"
                         f"{self.total} {what[:40]:40s} eta {eta:4.0f} s")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def run_eval(eval_set: EvalSet, prompts: list[Prompt], describers: dict, synth,
             similarity: Callable | None = None, sentinel_cfg: SentinelConfig | None = None,
             timeout_s: float = 10.0, quiet: bool = False) -> list[dict]:
    """One row per (prompt, model, frame). `describers` maps the requested model id to its
    describer (which may be the geometric fallback: its name says so)."""
    cfg = sentinel_cfg or SentinelConfig()
    measured = {f.frame_id: measure(f, eval_set, cfg) for f in eval_set.frames}
    colors = {f.frame_id: f.color() for f in eval_set.frames}
    progress = Progress(len(prompts) * len(describers) * len(eval_set.frames), quiet)
    rows = []
    for model_id, describer in describers.items():
        for prompt in prompts:
            for frame in eval_set.frames:
                rows.append(_answer(frame, measured[frame.frame_id], colors[frame.frame_id],
                                    prompt, model_id, describer, synth, similarity, timeout_s))
                progress.step(f"{prompt.name} x {model_id} {frame.frame_id}")
    return rows


def _answer(frame: EvalFrame, m: Measured, rgb: np.ndarray, prompt: Prompt, model_id: str,
            describer, synth, similarity, timeout_s: float) -> dict:
    truth = frame.label
    row = {"prompt": prompt.name, "model": model_id, "describer": describer.name,
           "frame": frame.frame_id, "true_label": truth.label, "true_side": truth.side,
           "true_band": truth.band, "true_distance_m": truth.distance_m,
           "triggered": m.hazard is not None}
    if m.hazard is None:
        return row
    h = m.hazard
    text = prompt.for_hazard(h.distance, h.side, m.band)
    row.update(measured_distance_m=round(h.distance, 3), measured_side=h.side,
               measured_band=m.band, prompt_text=text)
    error = ""
    t0 = time.perf_counter()
    try:
        answer = describer.describe(rgb, text, h, time.monotonic() + timeout_s) or ""
    except Exception as exc:  # one failing answer is a row, not the end of the run
        answer, error = "", f"{type(exc).__name__}: {exc}"
    total = time.perf_counter() - t0
    stats = getattr(describer, "last_stats", {}) if describer.is_model else {}
    spoken = sentence(answer, h.distance, h.bearing_deg, m.band)
    try:
        spoken_s = round(synth.synthesize(spoken).duration_s, 3)
    except Exception as exc:
        spoken_s, error = math.nan, error or f"TTS: {exc}"
    row.update(answer=answer.strip(), error=error,
               preprocess_ms=_ms(stats.get("preprocess_s")),
               generate_ms=_ms(stats.get("generate_s")), total_ms=round(total * 1e3, 3),
               spoken=spoken, spoken_words=len(spoken.split()), spoken_s=spoken_s,
               similarity=None if similarity is None else round(similarity(answer, truth.names),
                                                                 4),
               **score(answer, truth.names, h.side, h.distance, m.band, truth.side))
    return row


def _ms(seconds) -> float | None:
    return None if seconds is None else round(seconds * 1e3, 3)
