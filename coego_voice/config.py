"""Typed configuration for the voice loop, loaded from TOML and validated with messages that
name the field and the accepted range.

Construction-time settings (ROI, thresholds, model) live in `SentinelConfig`, `VLMConfig` and
friends; `NarrationSettings` holds what may change while running (cooldowns, verbosity, voice).

Example:
    >>> cfg = load_config(None)          # embedded defaults
    >>> cfg.sentinel.trigger_distance
    1.2
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

from msgspec import Meta

# the schema machinery lives in the lower layer, so both packages raise the same ConfigError
from coego_nav.config import (
    ConfigError, Count, Delay, Duration, Fraction, NavConfig, NonNegative, Positive, Schema,
    load_toml_config, require,
)
from coego_nav.geometry import CameraMount

__all__ = ["ConfigError", "NavConfig", "VoiceConfig", "load_config"]


Degrees = Annotated[float, Meta(ge=-180, le=180)]


@dataclass
class MountConfig(Schema):
    """Camera placement on the robot; angles in degrees here because people write them so."""

    SECTION = "mount"

    height: Annotated[float, Meta(gt=0, lt=3)] = 0.40  # m above the floor
    pitch_deg: Annotated[float, Meta(ge=-80, le=80)] = 0.0
    yaw_deg: Degrees = 0.0
    roll_deg: Degrees = 0.0
    x: float = 0.0
    y: float = 0.0

    def to_mount(self):
        """The geometry object (radians) used by the math."""
        return CameraMount(self.height, math.radians(self.pitch_deg), math.radians(self.yaw_deg),
                           math.radians(self.roll_deg), self.x, self.y)


@dataclass
class SentinelConfig(Schema):
    """The geometric trigger.

    `trigger_distance` (1.2 m): at a guide-dog pace of about 0.8 m/s this leaves 1.5 s, enough
    for the urgent cue (< 0.1 s), a short sentence and a human reaction time of about 0.7 s.
    """

    SECTION = "sentinel"

    roi: tuple[Fraction, Fraction, Fraction, Fraction] = (0.15, 0.05, 0.85, 0.95)  # u0 v0 u1 v1
    trigger_distance: Annotated[float, Meta(gt=0.2, le=5)] = 1.2
    release_margin: Annotated[float, Meta(ge=0, le=2)] = 0.15
    urgent_distance: Positive = 0.6
    min_range: NonNegative = 0.17
    max_range: Positive = 6.0
    ground_tolerance: Annotated[float, Meta(ge=0, lt=0.5)] = 0.04
    ground_slope_deg: Annotated[float, Meta(ge=0, le=15)] = 3.0  # band grows tan(this) per m
    max_height: Positive = 2.2
    corridor_half_width: Positive = 0.6
    min_cluster_px: Count = 300
    percentile: Annotated[float, Meta(ge=0, le=50)] = 5.0
    debounce_frames: Count = 2
    release_frames: Count = 3
    min_valid_fraction: Annotated[float, Meta(ge=0, lt=1)] = 0.15
    blind_frames: Count = 3
    sample_step: Count = 4  # ROI grid spacing in pixels

    def rules(self) -> None:
        u0, v0, u1, v1 = self.roi
        require(u0 < u1 and v0 < v1, "sentinel.roi",
                f"must be [u0, v0, u1, v1] with u0 < u1 and v0 < v1, got {list(self.roi)}")
        require(self.urgent_distance <= self.trigger_distance, "sentinel.urgent_distance",
                f"must be at most trigger_distance ({self.trigger_distance} m), "
                f"got {self.urgent_distance}")
        require(self.min_range < self.max_range, "sentinel.min_range",
                f"must be below max_range ({self.max_range}), got {self.min_range}")
        require(self.max_height > self.ground_tolerance, "sentinel.max_height",
                f"must be above ground_tolerance ({self.ground_tolerance}), "
                f"got {self.max_height}")


VERBOSITIES = ("quiet", "normal", "detailed")
Verbosity = Literal["quiet", "normal", "detailed"]


@dataclass
class NarrationSettings(Schema):
    """Narration policy knobs that may change while running."""

    # the same thing is not said again within this (Microsoft Soundscape: 60 s per callout)
    SECTION = "narration"

    cooldown_s: Delay = 60.0
    # repeat inside the cooldown if now nearer than this x before
    closer_factor: Annotated[float, Meta(gt=0, le=1)] = 0.6
    # descriptions, at most: with the safety cues, under the 45 words a minute a walker
    # can follow while listening to the street
    max_words_per_minute: Positive = 30.0
    # a description not back by then is dropped: the trigger's 1.2 m at 0.8 m/s is 1.5 s to
    # the obstacle; the measured 24-token describe took 0.97-1.0 s (max 1.2 s) beside the loop
    description_deadline_s: Delay = 1.5
    color_tolerance_s: Delay = 0.1
    blind_cooldown_s: Delay = 15.0
    speak_clear: bool = False
    # quiet: earcons, speech for hazards at body height and faults (and the formation);
    # normal: and what an obstacle is; detailed: and the robot's stops and sidesteps spoken
    verbosity: Verbosity = "normal"
    gap_s: Delay = 0.25  # silence between two cues (safety cues do not wait for it)
    resume_fraction: Annotated[float, Meta(gt=0, le=1)] = 0.8  # "resume" at this x its command


@dataclass
class VLMConfig(Schema):
    """Which describer to use. `model = "geometric"` needs no weights."""

    SECTION = "vlm"

    model: str = "smolvlm-256m-onnx"
    path: str = ""  # explicit weights folder, overrides the registry lookup
    prompt: str = "paper"
    max_new_tokens: Annotated[int, Meta(ge=1, le=256)] = 24
    # the worker is given up on after this: the int8 SmolVLM-256M stand-in's 24-token describe
    # took 0.97-1.0 s median, 1.12-1.20 s max in two runs beside the dog's loop on 2 cores;
    # 1.5 s is that max and a quarter more
    timeout_s: Duration = 1.5
    quantize_int8: bool = True
    # how much lower than the control loop the describer's threads run (Linux nice): the CPU
    # goes to the loop first (coego bench --vlm, loop_p99_during_vlm_ms)
    nice: Annotated[int, Meta(ge=0, le=19)] = 10


@dataclass
class AudioConfig(Schema):
    """Where speech goes: `sink = "auto"` plays through sounddevice, falling back to WAV files."""

    SECTION = "audio"

    sink: Literal["auto", "sounddevice", "wav", "null"] = "auto"
    wav_dir: str = "coego_audio"
    pan_by_bearing: bool = True
    voice_rate_wpm: Annotated[int, Meta(ge=80, le=400)] = 175


@dataclass
class VoiceConfig(Schema):
    """Everything the voice loop needs."""

    SECTION = "voice"

    mount: MountConfig = field(default_factory=MountConfig)
    sentinel: SentinelConfig = field(default_factory=SentinelConfig)
    narration: NarrationSettings = field(default_factory=NarrationSettings)
    vlm: VLMConfig = field(default_factory=VLMConfig)
    audio: AudioConfig = field(default_factory=AudioConfig)
    nav: NavConfig = field(default_factory=NavConfig)


def load_config(path: str | Path | None, overrides: dict | None = None) -> VoiceConfig:
    """Defaults, updated from the TOML file at `path` (if any), then from `overrides`."""
    return load_toml_config(VoiceConfig, path, overrides)
