"""The priority arbiter: merges asynchronous velocity commands into one output at a fixed rate.

Semantics follow twist_mux (a priority and a timeout per input; an expired input is masked)
and Nav2's collision monitor (a stale source stops the robot), with what both lack here:

- the output never goes silent: with no fresh active input it is an active zero, repeated;
- commands say `active` explicitly, so a brake (`v = 0`, active) wins over a moving APF;
  `eps` is only a deadband for noisy sources;
- an override that ends is held for `hold_s` (same output), then control returns while the
  speed limit ramps up from zero over `recovery_ramp_s`, so it does not chatter between sources;
- speeding up is acceleration-limited; slowing down is immediate; velocities are clamped;
- an e-stop lock beats everything, optionally engaged until its first heartbeat;
- every change of the selected source is a `SourceChange` (override, stale, estop, recovered).

Bad input (NaN, absurd speeds, unknown sources, stamps going backwards) is rejected and
counted; it never raises out of `submit` or `tick`.

Example:
    >>> arb = Arbiter(ArbiterConfig())
    >>> arb.submit(VelocityCommand(0.0, "apf", Twist(0.5, 0, 0)), received=0.0)
    True
    >>> first = arb.tick(0.02)
    >>> arb.submit(VelocityCommand(0.1, "apf", Twist(0.5, 0, 0)), received=0.1)
    True
    >>> later = arb.tick(0.2)  # ramping up from the initial stop
    >>> first.events[0].reason.value, later.selected, 0 < later.twist.vx < 0.5
    ('recovered', 'apf', True)
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

from coego_nav.admittance import limit
from coego_nav.config import ArbiterConfig
from coego_nav.messages import (
    ZERO, ChangeReason, CommandError, SourceChange, Twist, VelocityCommand,
)

STOP, IDLE, ESTOP = "stop", "idle", "estop"


@dataclass(frozen=True)
class ArbiterOutput:
    """What goes to the robot this tick, which source it came from, and what changed."""

    stamp: float
    twist: Twist
    selected: str
    braking: bool
    events: list[SourceChange] = field(default_factory=list)


class Arbiter:
    """The merge of command streams. One thread owns it (the control loop); inputs arrive
    through `submit`, which only stores the latest command per source."""

    def __init__(self, cfg: ArbiterConfig, clock: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        self.clock = clock
        self.counters: Counter[str] = Counter()
        self.errors: deque[str] = deque(maxlen=50)
        self._latest: dict[str, tuple[VelocityCommand, float]] = {}
        self._override_min = min(spec.priority for spec in cfg.inputs.values())
        self._base = min(cfg.inputs, key=lambda name: cfg.inputs[name].priority)  # the planner
        self.selected = STOP
        self.output = ZERO
        self.speed_cap = 1.0
        self._estop_engaged = cfg.estop_start_engaged
        self._estop_beat: float | None = None
        self._last_cmd: VelocityCommand | None = None  # the selected input's last command
        self._hold_until: float | None = None
        self._ramp_start: float | None = None
        self._last_tick: float | None = None

    # -- inputs -------------------------------------------------------------------------------
    def validate(self, cmd: VelocityCommand) -> None:
        """Raise `CommandError` for a command that must not be used."""
        if not isinstance(cmd, VelocityCommand) or not isinstance(cmd.twist, Twist):
            raise CommandError(f"not a VelocityCommand: {type(cmd).__name__}")
        if cmd.source not in self.cfg.inputs:
            raise CommandError(f"unknown source {cmd.source!r}; known: {sorted(self.cfg.inputs)}")
        t = cmd.twist
        values = (cmd.stamp, t.vx, t.vy, t.wz)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            raise CommandError(f"{cmd.source}: non-finite command {values}")
        lim, k = self.cfg.limits, self.cfg.absurd_factor
        if abs(t.vx) > k * lim.vx_max or abs(t.vy) > k * lim.vy_max or abs(t.wz) > k * lim.wz_max:
            raise CommandError(f"{cmd.source}: absurd speed ({t.vx:.2f}, {t.vy:.2f}, "
                               f"{t.wz:.2f}); more than {k}x the limits")
        last = self._latest.get(cmd.source)
        if last is not None and cmd.stamp < last[0].stamp:
            raise CommandError(f"{cmd.source}: stamp {cmd.stamp:.3f} older than the last "
                               f"accepted {last[0].stamp:.3f} (reordered or replayed)")

    def submit(self, cmd: VelocityCommand, received: float | None = None) -> bool:
        """Store the latest command of its source; False (counted, logged) if rejected."""
        try:
            self.validate(cmd)
        except CommandError as exc:
            self.counters["rejected"] += 1
            self.errors.append(str(exc))
            return False
        self._latest[cmd.source] = (cmd, self.clock() if received is None else received)
        self.counters[f"accepted:{cmd.source}"] += 1
        return True

    def estop(self, engaged: bool, received: float | None = None) -> None:
        """An e-stop message, which is also its heartbeat."""
        self._estop_engaged = bool(engaged)
        self._estop_beat = self.clock() if received is None else received

    def set_speed_cap(self, factor: float) -> None:
        """Scale the speed limits (e.g. 0.5 while the phone cannot see head height)."""
        if not (isinstance(factor, (int, float)) and math.isfinite(factor)):
            self.counters["rejected"] += 1
            self.errors.append(f"speed cap must be finite, got {factor!r}")
            return
        self.speed_cap = max(0.0, min(1.0, float(factor)))

    # -- the decision -------------------------------------------------------------------------
    def _fresh(self, name: str, now: float) -> VelocityCommand | None:
        entry = self._latest.get(name)
        if entry is None or now - entry[1] > self.cfg.inputs[name].timeout_s or now < entry[1]:
            return None
        return entry[0]

    def _estop_active(self, now: float) -> bool:
        timeout = self.cfg.estop_heartbeat_timeout_s
        if self._estop_engaged:
            return True
        return timeout > 0 and (self._estop_beat is None or now - self._estop_beat > timeout)

    def _choose(self, now: float) -> tuple[str, VelocityCommand | None]:
        inputs = self.cfg.inputs
        if self._estop_active(now):
            self._hold_until = None
            return ESTOP, None
        best: VelocityCommand | None = None
        for name, spec in inputs.items():
            cmd = self._fresh(name, now)
            if cmd is None:
                continue
            if cmd.active and (best is None or spec.priority > inputs[best.source].priority):
                best = cmd
        current = self.selected
        if (current in inputs and inputs[current].priority > self._override_min
                and self._last_cmd is not None
                and (best is None or inputs[best.source].priority < inputs[current].priority)):
            still = self._fresh(current, now)
            if still is not None and not still.active:  # ended, not silent: hold, then hand back
                if self._hold_until is None:
                    self._hold_until = now + self.cfg.hold_s
                if now < self._hold_until:
                    return current, self._last_cmd
        self._hold_until = None
        if best is not None:
            return best.source, best
        # Idle only while the base planner is alive and says "nothing to do"; a silent planner
        # is a stop for a lost sensor, even if an override input still chatters "inactive".
        return (IDLE if self._fresh(self._base, now) is not None else STOP), None

    def _reason(self, previous: str, new: str, now: float) -> tuple[ChangeReason, str]:
        inputs = self.cfg.inputs
        if new == ESTOP:
            return ChangeReason.ESTOP, "e-stop engaged or its heartbeat is missing"
        if new == STOP:
            return ChangeReason.STALE, f"no fresh command from {self._base} (last: {previous})"
        if new == IDLE:
            return ChangeReason.IDLE, "inputs fresh, none active"
        if previous == ESTOP:
            return ChangeReason.RECOVERED, "e-stop released"
        if previous in inputs:
            if inputs[new].priority > inputs[previous].priority:
                return ChangeReason.OVERRIDE, f"{new} outranks {previous}"
            if self._fresh(previous, now) is None:
                return ChangeReason.STALE, f"{previous} silent for more than " \
                                           f"{inputs[previous].timeout_s} s"
            return ChangeReason.RECOVERED, f"{previous} override ended"
        if inputs[new].priority > self._override_min:
            return ChangeReason.OVERRIDE, f"{new} active"
        return ChangeReason.RECOVERED, f"{previous} ended"

    def tick(self, now: float | None = None) -> ArbiterOutput:
        """Decide this cycle's output; call at `rate_hz`."""
        now = self.clock() if now is None else now
        if not math.isfinite(now) or (self._last_tick is not None and now < self._last_tick):
            self.counters["clock_backwards"] += 1
            self.errors.append(f"tick time {now!r} before the last tick {self._last_tick!r}: "
                               f"holding still")
            self.output = ZERO
            return ArbiterOutput(now, ZERO, self.selected, True)
        dt = 1.0 / self.cfg.rate_hz if self._last_tick is None else min(0.1, now - self._last_tick)
        self._last_tick = now
        selected, cmd = self._choose(now)
        events = []
        if selected != self.selected:
            reason, detail = self._reason(self.selected, selected, now)
            if selected in self.cfg.inputs and reason in (ChangeReason.RECOVERED,
                                                          ChangeReason.STALE):
                self._ramp_start = now  # handing back down: come up to speed gently
            braking = cmd is None or cmd.braking
            events.append(SourceChange(now, self.selected, selected, reason, braking, detail,
                                       cmd.hazard if cmd is not None else None))
            self.counters[f"change:{reason.value}"] += 1
            self.selected = selected
        self._last_cmd = cmd
        target = cmd.twist if cmd is not None else ZERO
        self.output = self._limit(target, now, dt)
        braking = cmd is None or cmd.braking
        return ArbiterOutput(now, self.output, selected, braking, events)

    def _limit(self, target: Twist, now: float, dt: float) -> Twist:
        scale = self.speed_cap
        if self._ramp_start is not None and self.cfg.recovery_ramp_s > 0:
            ramp = (now - self._ramp_start) / self.cfg.recovery_ramp_s
            if ramp >= 1.0:
                self._ramp_start = None
            else:
                scale *= max(0.0, ramp)
        eps = self.cfg.eps
        target = Twist(*(0.0 if abs(v) < eps else v for v in (target.vx, target.vy, target.wz)))
        return limit(target, self.output, self.cfg.limits, dt, scale)
