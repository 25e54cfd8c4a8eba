"""The one message the product reads, with the real IDL's field names."""

from dataclasses import dataclass, field


@dataclass
class IMUState_:
    rpy: list = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class SportModeState_:
    position: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    velocity: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    imu_state: IMUState_ = field(default_factory=IMUState_)
