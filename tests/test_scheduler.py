"""The speech scheduler on a clocked sink, in simulated time: who waits, who barges in, what
is dropped unsaid, and a stalled speaker."""

import numpy as np

from coego_voice.audio import Audio, NullSink
from coego_voice.messages import Priority, Utterance
from coego_voice.scheduler import Dropped, Ended, SpeechScheduler, Start


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def audio(seconds):
    return Audio(np.ones(int(seconds * 1000), np.int16), 1000)


def cue(text, priority=Priority.DESCRIPTION, **kw):
    return Utterance(0.0, text, priority, **kw)


class Rig:
    """A scheduler driving a clocked sink, the way the voice loop does."""

    def __init__(self, validity=lambda u: None, gap_s=0.0):
        self.clock = Clock()
        self.sink = NullSink(clock=self.clock)
        self.s = SpeechScheduler(self.clock, validity, gap_s=gap_s)
        self.log = []

    def apply(self, decisions):
        for d in decisions:
            if isinstance(d, Start):
                self.sink.play(d.cue.audio, d.cue.token, d.cue.utterance.text)
            self.log.append(d)
        return decisions

    def submit(self, text, seconds=1.0, priority=Priority.DESCRIPTION, **kw):
        return self.apply(self.s.submit(cue(text, priority, **kw), audio(seconds)))

    def run(self, seconds, step=0.01):
        end = self.clock.t + seconds
        while self.clock.t < end - 1e-9:
            self.clock.t = round(self.clock.t + step, 6)
            self.apply(self.s.playback(self.sink.events()))

    def said(self, how="ended"):
        return [d.cue.utterance.text for d in self.log if isinstance(d, Ended) and d.how == how]

    def started(self):
        return [d.cue.utterance.text for d in self.log if isinstance(d, Start)]


def test_equal_or_lower_priority_waits_its_turn_and_plays_whole():
    rig = Rig()
    rig.submit("coverage", priority=Priority.SAFETY)
    rig.submit("blind", priority=Priority.SAFETY)
    rig.submit("chair", priority=Priority.DESCRIPTION, ttl_s=5.0)
    rig.run(4.0)
    assert rig.said() == ["coverage", "blind", "chair"] and rig.said("cut") == []
    ends = [d.t for d in rig.log if isinstance(d, Ended)]
    assert ends == [1.0, 2.0, 3.0]  # the sink's timeline, not a words-per-second guess


def test_only_a_strictly_more_urgent_cue_barges_in_and_a_cut_safety_cue_is_said_again():
    rig = Rig()
    rig.submit("coverage lost", priority=Priority.SAFETY, cache_key="status:coverage")
    rig.run(0.3)
    rig.submit("formation", priority=Priority.STATUS, ttl_s=10)  # lower: waits
    rig.submit("blind", priority=Priority.SAFETY, ttl_s=10)  # equal: waits
    assert rig.said("cut") == []
    rig.run(0.2)
    rig.submit("head height", priority=Priority.URGENT)
    (cut,) = [d for d in rig.log if isinstance(d, Ended) and d.how == "cut"]
    assert cut.cue.utterance.text == "coverage lost" and cut.by == Priority.URGENT
    assert abs(cut.played_s - 0.5) < 1e-6
    rig.run(6.0)
    assert rig.started() == ["coverage lost", "head height", "coverage lost", "blind",
                             "formation"]
    assert rig.said() == ["head height", "coverage lost", "blind", "formation"]


def test_a_description_never_cuts_a_description_and_a_newer_same_key_replaces_the_queued():
    rig = Rig()
    rig.submit("chair", ttl_s=5)
    rig.submit("box", key="robot:2", ttl_s=5)
    rig.submit("big box", key="robot:2", ttl_s=5)
    (replaced,) = [d for d in rig.log if isinstance(d, Dropped)]
    assert replaced.cue.utterance.text == "box" and "replaced" in replaced.reason
    rig.run(3.0)
    assert rig.said() == ["chair", "big box"]


def test_a_queued_cue_past_its_time_to_live_or_no_longer_true_is_dropped_unsaid():
    gone = set()
    rig = Rig(validity=lambda u: "hazard gone" if u.about in gone else None)
    rig.submit("long one", seconds=3.0, priority=Priority.STATUS)
    rig.submit("late", ttl_s=1.0)
    rig.submit("lamp", priority=Priority.STATUS, about="robot:7", ttl_s=10)
    gone.add("robot:7")
    rig.run(5.0)
    reasons = {d.cue.utterance.text: d.reason for d in rig.log if isinstance(d, Dropped)}
    assert "within its 1 s" in reasons["late"] and reasons["lamp"] == "hazard gone"
    assert rig.started() == ["long one"]


def test_a_gap_separates_cues_but_safety_cues_do_not_wait_for_it():
    rig = Rig(gap_s=0.3)
    rig.submit("one", seconds=0.5, priority=Priority.STATUS)
    rig.submit("two", seconds=0.5, priority=Priority.STATUS)
    rig.run(2.0)
    starts = [d.cue.started for d in rig.log if isinstance(d, Start)]
    assert abs(starts[1] - 0.8) < 0.011
    rig.submit("three", seconds=0.5, priority=Priority.STATUS)
    rig.run(0.1)
    rig.submit("blind", seconds=0.5, priority=Priority.SAFETY)
    rig.run(1.5)
    assert rig.started()[-2:] == ["three", "blind"]


def test_malformed_cues_are_rejected_and_the_queue_goes_on():
    rig = Rig()
    for text in ("", "   ", "x" * 201):
        (d,) = rig.submit(text)
        assert isinstance(d, Dropped)
    assert isinstance(rig.apply(rig.s.submit(cue("ok"), Audio(np.zeros(0, np.int16), 1000)))[0],
                      Dropped)
    rig.submit("fine")
    rig.run(1.5)
    assert rig.said() == ["fine"] and rig.s.counters.rejected == 4


def test_a_stalled_speaker_is_timed_out_and_the_queue_goes_on():
    clock = Clock()
    s = SpeechScheduler(clock, stall_s=1.0, gap_s=0.0)
    (start,) = s.submit(cue("stuck", Priority.STATUS), audio(0.5))  # the sink never reports
    s.submit(cue("next", Priority.STATUS, ttl_s=10), audio(0.5))
    clock.t = 1.4
    assert s.update() == []
    clock.t = 1.6
    ended, nxt = s.update()
    assert isinstance(ended, Ended) and ended.how == "stalled" and not ended.heard
    assert isinstance(nxt, Start) and nxt.cue.utterance.text == "next"
    assert s.counters.stalled == 1


def test_the_same_cue_again_while_it_plays_is_dropped_but_a_new_one_of_its_key_waits():
    rig = Rig()
    rig.submit("Step in behind me.", priority=Priority.STATUS, key="formation")
    (dup,) = rig.submit("Step in behind me.", priority=Priority.STATUS, key="formation")
    assert isinstance(dup, Dropped) and "playing" in dup.reason
    rig.submit("Walk beside me.", priority=Priority.STATUS, key="formation", ttl_s=5)
    rig.run(2.5)
    assert rig.said() == ["Step in behind me.", "Walk beside me."]


def test_a_less_urgent_cue_never_replaces_a_queued_safety_cue_and_the_queue_is_bounded():
    rig = Rig()
    rig.submit("long", seconds=5.0, priority=Priority.URGENT)
    rig.submit("Camera lost.", priority=Priority.SAFETY, key="status:stale", ttl_s=20)
    (d,) = rig.submit("a description", key="status:stale", ttl_s=20)
    assert isinstance(d, Dropped) and "more urgent" in d.reason
    for k in range(40):
        rig.submit(f"cue {k}", ttl_s=float("nan"), key=f"k{k}")
    assert len(rig.s.queue) <= 16
    rig.run(40.0)  # a NaN time to live is a sane one: nothing stays queued forever
    assert rig.s.queue == [] and "Camera lost." in rig.said()
    assert len(rig.s.counters.by_reason) < 6


def test_a_cut_the_sink_makes_itself_ends_the_cue_at_once():
    from coego_voice.audio import PlaybackEvent

    clock = Clock()
    s = SpeechScheduler(clock, gap_s=0.0)
    (start,) = s.submit(cue("coverage", Priority.SAFETY), audio(2.0))
    s.submit(cue("next", Priority.STATUS, ttl_s=10), audio(0.5))
    clock.t = 0.3
    ended, nxt = s.playback([PlaybackEvent(start.cue.token, "cut", 0.3, 0.3)])
    assert isinstance(ended, Ended) and ended.how == "cut" and not ended.heard
    assert isinstance(nxt, Start) and nxt.cue.utterance.text == "next"
