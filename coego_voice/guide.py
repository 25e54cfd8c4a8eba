"""Both branches, the arbiter and the voice loop, wired so that speech follows motion.

- robot depth -> the voice loop's sentinel (narration) and the robot branch (v_APF);
- phone depth + gravity -> the phone branch (v_human), its coverage state (a speed cap and one
  spoken warning) and, optionally (coego_fused), its hazards into the robot's human-height
  costmap layer, with the robot's planner planning for the pair (both bodies clear);
- the formation: where the phone holds the pair without progress, the user is asked to step
  in behind the robot (single file), and beside it again once through;
- `tick` runs the arbiter; each change of its source becomes an `ArbiterEvent` for the
  narrator, which announces overrides with their reason, a stale stop once, never says
  "clear" while an override or stop holds, and merges the two branches' warnings of one hazard.

Example:
    >>> guide = Guide.for_tests()
    >>> guide.tick(0.0).selected   # nothing has spoken yet: an active zero
    'stop'
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

from coego_nav.arbiter import Arbiter, ArbiterOutput
from coego_nav.depth import DepthFrame
from coego_nav.formation import Formation
from coego_nav.messages import ChangeReason, CoverageEvent, SourceChange, Twist
from coego_nav.reactive import PhoneBranch, PhoneResult
from coego_nav.robot_branch import RobotBranch, RobotStep
from coego_nav.safety import CommandGuard
from coego_voice.loop import VoiceLoop
from coego_voice.messages import ArbiterEvent, ArbiterEventKind, PhoneHazardEvent


ALIGN_WINDOW_S = 1.5  # the phone's points reach the costmap after this long walking straight
ALIGN_MAX_TURN = math.radians(15)  # ... turning at most this much in all
ALIGN_MIN_WALK = 0.3  # m the robot walked forward in that window: the user walks behind it
ALIGN_MIN_USER_SPEED = 0.2  # m/s: a user standing or shuffling faces anywhere
ZONE_SAY_S = 2.0  # at most one spoken brake <-> evade change within an override per this


def to_arbiter_event(change: SourceChange, inputs) -> ArbiterEvent | None:
    """The narrator's view of an arbiter change; None for changes it has nothing to say on."""
    side = band = ""
    if change.hazard is not None:
        side, band = change.hazard.side, change.hazard.band
    reason = change.detail or change.reason.value
    if change.reason is ChangeReason.ESTOP:
        return ArbiterEvent(change.stamp, ArbiterEventKind.ESTOP, True, reason)
    if change.previous == "estop":
        return ArbiterEvent(change.stamp, ArbiterEventKind.ESTOP_RELEASED, False, reason)
    if change.reason is ChangeReason.OVERRIDE:
        point = change.hazard.point_user if change.hazard is not None else None
        return ArbiterEvent(change.stamp, ArbiterEventKind.OVERRIDE_STARTED, change.braking,
                            reason, side, band, point)
    if change.reason is ChangeReason.STALE and change.selected == "stop":
        return ArbiterEvent(change.stamp, ArbiterEventKind.STALE_STOP, True, reason)
    if change.selected in inputs and change.reason in (ChangeReason.RECOVERED,
                                                       ChangeReason.STALE):
        return ArbiterEvent(change.stamp, ArbiterEventKind.OVERRIDE_ENDED, False, reason)
    return None


class HazardNotice:
    """A hazard at the user's body within the phone's warning distance, told to the narrator
    once as it appears, override or not (the fused planner may steer around a lamp the robot
    passes under without the phone braking for it). Shared by the guide and the voice node."""

    def __init__(self, warning_distance: float):
        self.warning_distance = warning_distance
        self._seen: tuple[str, str] | None = None

    def update(self, hazard, now: float) -> PhoneHazardEvent | None:
        """The phone's latest hazard (a `HumanHazard` or None) -> an event at its onset."""
        seen = None
        if hazard is not None and hazard.band in ("torso", "head") \
                and hazard.distance <= self.warning_distance:
            seen = (hazard.side, hazard.band)
        new = seen is not None and seen != self._seen
        self._seen = seen
        if not new:
            return None
        return PhoneHazardEvent(now, hazard.side, hazard.band, hazard.distance,
                                hazard.point_user)


class Guide:
    """The whole guide-dog loop on one thread, with an injected clock."""

    def __init__(self, voice: VoiceLoop, clock: Callable[[], float] = time.monotonic,
                 plan_around_human_hazards: bool = False):
        cfg = voice.config
        self.voice = voice
        self.clock = clock
        self.robot = RobotBranch(cfg.nav, cfg.mount.to_mount())
        self.phone = PhoneBranch(cfg.nav, overhead=plan_around_human_hazards)
        self.arbiter = Arbiter(cfg.nav.arbiter, clock)
        self.plan_around_human_hazards = plan_around_human_hazards
        self._phone_zone = "inactive"
        self._zone_said_at = -math.inf
        self.guard = CommandGuard()
        self.guarded = 0  # ticks whose command the collision guard cut down
        self._motion: deque[tuple[float, float, float]] = deque(maxlen=90)  # (t, dx, dyaw)
        self.formation = Formation(cfg.nav.formation)
        self._commanded = Twist()  # the last command that went out
        self.notice = HazardNotice(cfg.nav.reactive.warning_distance)

    @classmethod
    def for_tests(cls, **kwargs) -> Guide:
        clock = kwargs.pop("clock", None) or (lambda: 0.0)
        return cls(VoiceLoop.for_tests(clock=clock), clock=clock, **kwargs)

    @property
    def records(self) -> list[dict]:
        return self.voice.records

    def robot_frame(self, frame: DepthFrame, goal_xy, motion=(0.0, 0.0, 0.0)) -> RobotStep:
        """A robot depth frame: narration first (the fast, cheap path), then v_APF."""
        self.voice.step(frame)
        dx, dyaw = (float(motion[0]), float(motion[2])) if len(motion) > 2 else (0.0, 0.0)
        now = self.clock()
        if self._motion and now > self._motion[-1][0]:  # a pending "resume" waits for speed
            speed = math.hypot(dx, float(motion[1])) / (now - self._motion[-1][0])
            self.voice.on_motion(speed, math.hypot(self._commanded.vx, self._commanded.vy))
        self._motion.append((now, dx, dyaw))
        if self.arbiter.selected != "apf":
            # another source drives (a brake, a sidestep): no progress is not a local minimum
            self.robot.planner.hold_progress()
        if self.plan_around_human_hazards:  # the planner plans for both bodies
            self.robot.pair_side = self._user_side()
        step = self.robot.process(frame, goal_xy, motion)
        self.arbiter.submit(step.command, self.clock())
        change = self.formation.update(self.clock(), dx, self.arbiter.selected == "phone")
        if change is not None:  # the user must hear it to step in behind (or beside again)
            self.voice.on_arbiter(change)
        return step

    def phone_frame(self, frame: DepthFrame, gravity, walking_speed: float = 0.0
                    ) -> PhoneResult | None:
        """A phone depth frame with its gravity vector; None when it was unusable."""
        result = self.phone.process(frame, gravity, walking_speed)
        if result is None:
            self.voice.record(self.clock(), "phone_rejected", error=self.phone.errors[-1])
            return None
        for event in result.events:
            if isinstance(event, CoverageEvent):
                cap = self.phone.cfg.reactive.coverage_speed_cap if event.lost else 1.0
                self.arbiter.set_speed_cap(cap)
                self.voice.on_arbiter(event)
        if self.plan_around_human_hazards and self._headings_aligned(walking_speed):
            self.robot.add_human_points(result.overhead_xy, self._user_side())
        # the phone keeps its brake and its evade in both conditions: leaving every evade to
        # the planner (which knows only what the phone reported while the pair walked straight)
        # walked the pair into cabinets (seeds 100-107: no trial completed, against 3); only
        # what is far in time can be left to it (`reactive.evade_within_s`, coego_fused)
        self.arbiter.submit(result.command, self.clock())
        notice = self.notice.update(result.hazard, self.clock())
        if notice is not None:
            self.voice.on_arbiter(notice)
        now = self.clock()
        if (self.arbiter.selected == "phone" and result.zone != self._phone_zone
                and result.zone != "inactive" and result.hazard is not None
                and now - self._zone_said_at >= ZONE_SAY_S):
            # brake <-> evade within one override: the same source, a new thing to say; a
            # hazard hovering at the stop distance flips the zone frame by frame, and saying
            # each flip would drown the user, so at most one such change per ZONE_SAY_S
            self._zone_said_at = now
            self.voice.on_arbiter(ArbiterEvent(now, ArbiterEventKind.ZONE_CHANGED,
                                               result.command.braking, result.command.reason,
                                               result.hazard.side, result.hazard.band,
                                               result.hazard.point_user))
        self._phone_zone = result.zone
        return result

    def _user_side(self) -> float:
        """Where the user walks across the robot's track: the harness's offset side by side,
        0 in single file."""
        return self.formation.lateral_offset(self.voice.config.nav.user.offset_y)

    def _headings_aligned(self, walking_speed) -> bool:
        """The phone's points reach F_R assuming the user faces the robot's way. That holds
        once the robot has walked straight for a while with the user walking behind it; not
        while it turns, nor for a while after (the user follows with a lag), nor while the
        pair stands (a standing user's chest faces anywhere)."""
        if not (isinstance(walking_speed, (int, float))
                and walking_speed >= ALIGN_MIN_USER_SPEED):  # NaN compares False
            return False
        now = self.clock()
        window = [(dx, dyaw) for t, dx, dyaw in self._motion if now - t <= ALIGN_WINDOW_S]
        walked = sum(dx for dx, _ in window)
        turned = sum(abs(dyaw) for _, dyaw in window)
        return walked >= ALIGN_MIN_WALK and turned <= ALIGN_MAX_TURN

    def tick(self, now: float | None = None) -> ArbiterOutput:
        """One arbiter cycle; its source changes go to the narrator. The output passes the
        robot's own collision guard (an override must not drive it into what it sees)."""
        out = self.arbiter.tick(self.clock() if now is None else now)
        safe = self.guard(self.robot.costmap, out.twist, out.selected)
        if safe != out.twist:
            self.guarded += 1
            out = ArbiterOutput(out.stamp, safe, out.selected, out.braking, out.events)
        self._commanded = out.twist
        for change in out.events:
            self.voice.record(change.stamp, "source_change", **change.to_json())
            event = to_arbiter_event(change, self.arbiter.cfg.inputs)
            if event is not None:
                self.voice.on_arbiter(event)
        return out
