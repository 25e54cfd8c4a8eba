"""Side by side or single file: the pair's formation, from how long the phone has held them.

The harness walks the user beside the robot (`user.offset_y`, about 0.3 m to its right). Where
a hazard at body height leaves a gap narrower than the pair, the phone brakes and sidesteps,
and no sidestep clears both bodies: the robot reaches one side (a wall) before the user's
corridor leaves the hazard. A guide-dog team goes single file there: the handler steps in
behind the dog, and the gap need only be as wide as the wider of the two.

`Formation` asks for single file once the phone has held the pair (its override selected) for
`hold_s` while the robot walked less than `min_progress_m` forward, and for side by side
again once the robot has walked `release_m` forward since, with the phone not holding.

Example:
    >>> f = Formation(FormationConfig(hold_s=3.0))
    >>> [f.update(t, 0.0, holding=True) for t in (0.0, 1.0, 2.0)]
    [None, None, None]
    >>> f.update(3.0, 0.0, holding=True).single_file
    True
"""

from __future__ import annotations

import math
from collections import deque

from coego_nav.config import FormationConfig
from coego_nav.messages import FormationEvent


class Formation:
    """The pair's formation, updated once per robot frame with the odometry's forward step."""

    def __init__(self, cfg: FormationConfig | None = None):
        self.cfg = cfg or FormationConfig()
        self.single_file = False
        self._walked = 0.0  # forward odometry, m
        self._held: deque[tuple[float, float]] = deque()  # (t, walked) while the phone holds
        self._single_from = 0.0

    def lateral_offset(self, beside: float) -> float:
        """Where the user walks across the robot's track: `beside` (the harness's offset) side
        by side, on the track itself in single file."""
        return 0.0 if self.single_file else beside

    def update(self, now: float, forward_m: float, holding: bool) -> FormationEvent | None:
        """One robot frame: `forward_m` walked since the last, `holding` while the phone's
        override drives. Returns the change, if this frame makes one."""
        if isinstance(forward_m, (int, float)) and math.isfinite(forward_m):
            self._walked += float(forward_m)  # otherwise no odometry this frame
        if not self.cfg.enabled:
            return None
        if not holding:
            self._held.clear()
        else:
            self._held.append((now, self._walked))
            while len(self._held) > 1 and now - self._held[1][0] >= self.cfg.hold_s:
                self._held.popleft()  # keep the newest entry at least hold_s old
        if self.single_file:
            if not holding and self._walked - self._single_from >= self.cfg.release_m:
                self.single_file = False
                return FormationEvent(now, False, f"{self._walked - self._single_from:.1f} m "
                                                  "walked in single file, the phone quiet")
            return None
        if self._held and now - self._held[0][0] >= self.cfg.hold_s and \
                self._walked - self._held[0][1] < self.cfg.min_progress_m:
            self.single_file = True
            self._single_from = self._walked
            self._held.clear()
            return FormationEvent(now, True, f"held by the phone {self.cfg.hold_s:.0f} s "
                                             f"with under {self.cfg.min_progress_m} m walked")
        return None
