"""The three nodes, one per device, and how they run: alone (`coego node dog|human|voice`,
over Zenoh) or together on the in-process bus (`coego daemon`, the default on the Go2).

- dog (Go2 compute unit): robot camera -> robot branch (v_APF) -> arbiter, which also takes
  the phone's and teleop's commands and the e-stop from the bus -> collision guard -> driver
  (start-up gate, watchdog, StopMove on exit). The base's odometry, where it has one, moves
  the costmap's memory. Publishes its commands, the arbiter's changes and output, the pair's
  formation (single file where the phone holds them) and (every n-th) robot depth frame for
  the voice node.
- human (the phone side): phone camera + gravity -> phone branch -> the phone's report (its
  brake/evade command, zone, coverage) and hazard onsets; the handler's typed intents. A phone
  that falls silent is the dog's to notice (it slows, and the voice says so).
- voice: depth frames -> the voice loop (trigger, narration, TTS); the arbiter's changes and
  the coverage state keep speech coherent with motion, formation changes are said; a dog
  node that stops publishing its health is announced ("Stop. The robot is not responding.")
  once.

Each node queues what the bus delivers and handles it on its own loop thread; everything a
node receives goes through one `wire.Decoder`, which counts what it rejects.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import Counter, deque
from collections.abc import Callable

from coego_nav.bus import Bus, Topics
from coego_nav.geometry import pose_delta
from coego_nav.messages import (
    ChangeReason, CoverageEvent, FormationEvent, HazardOnset, IntentChange, SourceChange,
    ZoneChange,
)
from coego_nav.intent import IntentError
from coego_nav.pair import DogSide, PhoneSide
from coego_nav.sources.reader import SourceReader
from coego_nav.wire import (
    MAX_SPEED, ArbiterChange, Color, Command, Coverage, Decoder, Encoder, Estop, HazardReport,
    Health, IntentState, Narration, RobotOutput, Zone, command_from_wire, command_to_wire,
    frame_to_wire, hazard_from_wire, hazard_to_wire, report_from_wire, report_to_wire,
    to_builtins,
)
from coego_nav.wire import Formation as FormationMsg  # beside coego_nav.formation.Formation
from coego_nav.wire import Intent as IntentMsg
from coego_voice.daemon.config import DaemonConfig
from coego_voice.daemon.health import LoopTimer, rss_mb, write_health_file
from coego_voice.daemon.intents import KeyboardIntents
from coego_voice.daemon.robots import Driver, Robot
from coego_voice.messages import ArbiterEvent, ArbiterEventKind
from coego_voice.nav_events import voice_event
from coego_voice.outputs import Described, SpeechStarted, Triggered, VoiceOutput

log = logging.getLogger(__name__)
INBOX_SIZE = 2000  # messages waiting for the loop; beyond, the oldest are dropped (counted)


class Node:
    """What every node has: a role, the bus, an encoder, a decoder and an inbox."""

    role = "node"

    def __init__(self, cfg: DaemonConfig, bus: Bus, clock: Callable[[], float] = time.monotonic):
        self.cfg = cfg
        self.bus = bus
        self.clock = clock
        self.topics = Topics(cfg.bus.prefix)
        key = cfg.bus.key()
        self.encoder = Encoder(self.role, key, clock)
        self.decoder = Decoder(key, cfg.bus.max_age_s, clock)
        self.inbox: queue.Queue = queue.Queue(maxsize=INBOX_SIZE)
        self.wake = threading.Event()  # shared by the nodes of one loop (see `run`)
        self.readers: dict[str, SourceReader] = {}
        self.timer = LoopTimer()
        self.started = clock()
        self.peers: dict[str, float] = {}  # node -> receipt time of its last health
        self.notes: deque[str] = deque(maxlen=20)  # what went wrong lately, for health
        self._health_at = -math.inf
        self.listen(self.topics.health("*"))

    def listen(self, pattern: str, urgent: bool = False) -> None:
        """Queue what arrives on `pattern`; `urgent` also wakes the loop at once (an override
        must not wait for the next tick)."""
        def on_message(topic: str, data: bytes) -> None:
            item = (topic, data, self.clock())
            try:
                self.inbox.put_nowait(item)
            except queue.Full:  # a stalled loop or a flood: keep the newest
                self.decoder.rejected["inbox_full"] += 1
                try:
                    self.inbox.get_nowait()
                except queue.Empty:
                    pass
                self.inbox.put_nowait(item)
            if urgent:
                self.wake.set()

        self.bus.subscribe(pattern, on_message)

    def publish(self, topic: str, msg) -> None:
        try:
            self.bus.publish(topic, self.encoder.encode(msg))
        except Exception as exc:  # a transport hiccup must not stop the loop
            log.error("publish on %s failed: %s", topic, exc)

    def drain(self) -> list[tuple[object, float]]:
        """Decoded messages from the inbox with their receipt times (peer health noted)."""
        out = []
        while True:
            try:
                topic, data, received = self.inbox.get_nowait()
            except queue.Empty:
                return out
            msg = self.decoder.decode(data, received)
            if msg is None or msg.sender == self.role:
                continue
            wrong = self.topics.vet(topic, msg)
            if wrong is not None:  # a message is only ever taken from its own topic
                self.decoder.reject(wrong, f"{type(msg).__name__} from {msg.sender!r} on "
                                           f"{topic}", received)
                continue
            if isinstance(msg, Health):
                self.peers[msg.node] = received
            out.append((msg, received))

    def step(self, now: float) -> None:
        raise NotImplementedError

    def health(self, now: float) -> Health:
        rejected = Counter(self.decoder.rejected)
        for reader in self.readers.values():  # a bus camera has its own decoder
            decoder = getattr(reader.source, "decoder", None)
            if decoder is not None:
                rejected.update(decoder.rejected)
        return Health(node=self.role, uptime_s=round(now - self.started, 1),
                      sources={name: r.stats() for name, r in self.readers.items()},
                      rejected=dict(rejected), loop_ms=self.timer.summary(),
                      rss_mb=rss_mb(), notes=list(self.notes)[-5:])

    def maybe_health(self, now: float) -> bool:
        """Health, once a period; whether it was due (and so published)."""
        if now - self._health_at < self.cfg.health.period_s:
            return False
        self._health_at = now
        h = self.health(now)
        self.publish(self.topics.health(self.role), h)
        write_health_file(self.cfg.health.file, self.role, health_dict(h))
        return True

    def start(self) -> None:
        for reader in self.readers.values():
            if not reader.started:
                reader.start()

    def close(self) -> None:
        for reader in self.readers.values():
            reader.stop()


def health_dict(h: Health) -> dict:
    return to_builtins(h)


class DogNode(Node):
    """The pair controller's dog side (`coego_nav.pair.DogSide`) on the bus: robot camera,
    the phone's reports, teleop, the e-stop and the handler's intent in; the guarded command
    to the driver, and the pair's events out for the voice node."""

    role = "dog"

    def __init__(self, cfg: DaemonConfig, bus: Bus, camera, robot: Robot,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__(cfg, bus, clock)
        nav = cfg.voice.nav
        self.readers["robot"] = SourceReader(camera, clock=clock)
        self.pair = DogSide(nav, cfg.voice.mount.to_mount(), clock)
        self.driver = Driver(robot, cfg.watchdog.command_timeout_s, clock)
        self._last_pose: tuple[float, float, float] | None = None
        # robot_only: nobody else steers (teleop aside)
        self.remote_sources = set(nav.arbiter.inputs) - {"apf"} - \
            (set() if nav.uses_phone else {"phone"})
        self.was_ready = self.ever_ready = self._startup_warned = False
        self.frames = 0
        self._last_output = (0.0, 0.0, 0.0)
        self._last_frame_at: float | None = None
        self._coverage: Coverage | None = None  # the phone's view of head height, as last told
        for source in sorted(self.remote_sources):
            self.listen(self.topics.cmd(source), urgent=True)
        self.listen(self.topics.cmd("apf"))  # anyone else speaking as the APF is counted
        self.listen(self.topics.estop, urgent=True)
        self.listen(self.topics.intent, urgent=True)

    @property
    def arbiter(self):
        return self.pair.arbiter

    def _handle(self, msg, received: float) -> None:
        if isinstance(msg, Command):
            if msg.source not in self.remote_sources:
                self.decoder.rejected["foreign_source"] += 1  # nobody else may speak as apf
                return
            if msg.source == "phone":
                self._publish_events(self.pair.phone_report(report_from_wire(msg, received),
                                                            received))
            else:
                self.pair.command(command_from_wire(msg, received), received)
        elif isinstance(msg, Estop):
            self.pair.estop(msg.engaged, received)
        elif isinstance(msg, IntentMsg):
            try:
                change = self.pair.set_intent(msg.intent, received)
            except IntentError:  # the wire vets intents; a drifted list must not stop the loop
                self.decoder.rejected["schema"] += 1
                return
            if change is not None:
                self._publish_events([change])

    def _motion(self, now: float) -> tuple[float, float, float]:
        """The robot's motion since the last frame, to shift the costmap's memory with it:
        from the base's odometry when it has one, else dead-reckoned from what was commanded
        (which is wrong exactly when it matters: the robot lagging, slipping or blocked)."""
        dt = 0.0 if self._last_frame_at is None else min(0.5, now - self._last_frame_at)
        self._last_frame_at = now
        pose = self.driver.robot.odometry()
        if pose is None:
            self._last_pose = None
            vx, vy, wz = self._last_output
            return vx * dt, vy * dt, wz * dt
        last, self._last_pose = self._last_pose, pose
        return (0.0, 0.0, 0.0) if last is None else pose_delta(last, pose)

    def step(self, now: float) -> None:
        for msg, received in self.drain():
            self._handle(msg, received)
        reader = self.readers["robot"]
        frame = reader.take()
        if frame is not None:
            self.frames += 1
            out = self.pair.robot_frame(frame.depth, self._motion(now), now)
            self.publish(self.topics.cmd("apf"), command_to_wire(out.step.command))
            self._publish_events(out.events)
            every = self.cfg.publish_robot_depth_every
            if every and self.frames % every == 0:
                if frame.color is not None:  # first: the receiver pairs it with the depth
                    self._publish_color(frame.color)
                self.publish(self.topics.depth("robot"), frame_to_wire(frame.depth))
        ready = reader.age(now) <= self.cfg.watchdog.sensor_fresh_s
        if (not self.ever_ready and not ready and not self._startup_warned
                and now - self.started > self.cfg.watchdog.startup_timeout_s):
            self._startup_warned = True  # still standing; said once, in the log and health
            log.error("no robot camera data %.0f s after start (%s); the robot stays put",
                      now - self.started, reader.last_error or "no frame yet")
            self.notes.append("no robot camera data since start")
        self.ever_ready = self.ever_ready or ready
        tick = self.pair.tick(now)
        out, twist = tick.output, tick.output.twist
        events = list(tick.events)
        if self.was_ready and not ready:
            # blind: stand, and say why, whatever source was driving
            events.append(SourceChange(now, out.selected, "stop", ChangeReason.STALE, True,
                                       "robot camera lost"))
            self.notes.append(f"robot camera lost: {reader.last_error}")
        self.was_ready = ready
        self.driver.send(twist.vx, twist.vy, twist.wz, ready=ready)
        self._last_output = (twist.vx, twist.vy, twist.wz) if ready else (0.0, 0.0, 0.0)
        self._publish_events(events)
        speed = self.pair.speed
        self.publish(self.topics.output, RobotOutput(
            vx=twist.vx, vy=twist.vy, wz=twist.wz, selected=out.selected if ready else "stop",
            braking=out.braking or not ready,
            # measured; an odometry jump must not cost the whole message (the wire caps it)
            speed=round(min(speed, MAX_SPEED), 4) if math.isfinite(speed) and ready else -1.0))

    def maybe_health(self, now: float) -> bool:
        """Health, and with it the coverage again: it is a state, not an event, so a voice
        node that missed its change (a message lost while the bus re-routes, a restart)
        catches up within a period; the narrator takes a repeat of a known state as nothing."""
        due = super().maybe_health(now)
        if due and self._coverage is not None:
            self.publish(self.topics.coverage, self._coverage)
        return due

    def _publish_events(self, events) -> None:
        """The pair's events, each on its topic, for the voice node (and the recording)."""
        for e in events:
            if isinstance(e, SourceChange):
                self.publish(self.topics.change, ArbiterChange(
                    previous=e.previous, selected=e.selected, reason=e.reason.value,
                    braking=e.braking, detail=e.detail, hazard=hazard_to_wire(e.hazard)))
            elif isinstance(e, CoverageEvent):
                self._coverage = Coverage(lost=e.lost, pitch_deg=e.pitch_deg, cause=e.cause)
                self.publish(self.topics.coverage, self._coverage)
            elif isinstance(e, ZoneChange):
                self.publish(self.topics.zone, Zone(braking=e.braking, reason=e.reason[:500],
                                                    hazard=hazard_to_wire(e.hazard)))
            elif isinstance(e, FormationEvent):
                self.publish(self.topics.formation,
                             FormationMsg(single_file=e.single_file, reason=e.reason))
            elif isinstance(e, IntentChange):
                log.info("intent %s -> %s: %s", e.previous, e.intent, e.reason)
                self.publish(self.topics.intent_state, IntentState(
                    intent=e.intent, previous=e.previous, reason=e.reason[:500]))

    def _publish_color(self, color) -> None:
        import cv2

        ok, jpeg = cv2.imencode(".jpg", color.rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
        if ok:
            self.publish(self.topics.color("robot"), Color(frame_id=color.frame_id,
                                                           format="jpeg", data=jpeg.tobytes()))

    def health(self, now: float) -> Health:
        h = super().health(now)
        h.selected = self.arbiter.selected
        h.rejected.update({f"arbiter_{k}": v for k, v in self.arbiter.counters.items()
                           if k == "rejected"})
        return h

    def close(self) -> None:
        self.driver.close()  # StopMove first: the cameras can take their time
        super().close()


class HumanNode(Node):
    """The pair controller's phone side (`coego_nav.pair.PhoneSide`) on the bus: phone camera
    and gravity in; its report (the phone's command) for the dog, hazard onsets for the
    voice. A phone that stops reporting is the dog side's to notice (it slows, and the voice
    says so), whether this node or only its camera died."""

    role = "human"

    def __init__(self, cfg: DaemonConfig, bus: Bus, camera,
                 clock: Callable[[], float] = time.monotonic,
                 keyboard: KeyboardIntents | None = None):
        super().__init__(cfg, bus, clock)
        self.readers["phone"] = SourceReader(camera, clock=clock)
        self.side = PhoneSide(cfg.voice.nav)
        self.keyboard = keyboard  # the handler's intents, typed on the phone side
        self.walking_speed = 0.0
        self.camera_ok = False
        self.listen(self.topics.output)

    @property
    def branch(self):
        return self.side.branch

    def start(self) -> None:
        super().start()
        if self.keyboard is not None and not self.keyboard.started:
            self.keyboard.start()

    def step(self, now: float) -> None:
        for msg, _ in self.drain():
            if isinstance(msg, RobotOutput):
                # the user follows the robot on its rigid handle: its measured speed
                self.walking_speed = max(msg.speed, 0.0)
        for intent in self.keyboard.take() if self.keyboard is not None else ():
            self.publish(self.topics.intent, IntentMsg(intent=intent))
        if not self.cfg.voice.nav.uses_phone:  # robot_only: the phone side only types intents
            return
        reader = self.readers["phone"]
        frame = reader.take()
        if frame is not None:
            step = self.side.process(frame.depth, frame.gravity, self.walking_speed, now)
            if step.report is None:  # the phone branch counts and logs why
                return
            self.camera_ok = True
            self.publish(self.topics.cmd("phone"), report_to_wire(step.report))
            for event in step.events:
                if isinstance(event, HazardOnset):
                    self.publish(self.topics.hazard, HazardReport(
                        origin="phone", hazard=hazard_to_wire(event.hazard)))
        elif self.camera_ok and reader.age(now) > self.cfg.watchdog.sensor_fresh_s:
            self.camera_ok = False
            self.notes.append(f"phone camera lost: {reader.last_error}")


class VoiceNode(Node):
    """The voice loop, kept coherent with what the arbiter does. It observes the loop's
    outputs: each utterance started is published as it starts, hazard onsets and the model's
    latency go to health; it keeps only the last sentences, so hours of running cost
    nothing."""

    role = "voice"

    def __init__(self, cfg: DaemonConfig, bus: Bus, camera, loop,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__(cfg, bus, clock)
        self.readers["voice"] = SourceReader(camera, clock=clock)
        self.loop = loop
        self.spoken: deque[str] = deque(maxlen=20)  # the last sentences, for status and tests
        self.hazards = 0  # hazard onsets the trigger reported
        self.last_hazard_at = -math.inf
        self.robot_gone = False
        self.vlm_latency_ms = -1.0
        self.inputs = cfg.voice.nav.arbiter.inputs
        self.uses_phone = cfg.voice.nav.uses_phone  # robot_only: no phone hazard is said
        for pattern in (self.topics.change, self.topics.coverage, self.topics.formation,
                        self.topics.hazard, self.topics.zone, self.topics.output,
                        self.topics.intent_state):
            self.listen(pattern)
        loop.add_observer(self._on_output)

    def _handle(self, msg, received: float) -> None:
        """The pair's events from the bus, as the study's guide hands them over in-process."""
        event = None
        if isinstance(msg, ArbiterChange):
            try:
                reason = ChangeReason(msg.reason)
            except ValueError:
                self.decoder.rejected["schema"] += 1
                return
            event = SourceChange(received, msg.previous, msg.selected, reason, msg.braking,
                                 msg.detail, hazard_from_wire(msg.hazard, received))
        elif isinstance(msg, Coverage):
            event = CoverageEvent(received, msg.lost, msg.pitch_deg, msg.cause)
        elif isinstance(msg, FormationMsg):
            event = FormationEvent(received, msg.single_file, msg.reason)
        elif isinstance(msg, Zone):
            event = ZoneChange(received, msg.braking, msg.reason,
                               hazard_from_wire(msg.hazard, received))
        elif isinstance(msg, HazardReport) and msg.origin == "phone" and self.uses_phone:
            event = HazardOnset(received, hazard_from_wire(msg.hazard, received))
        elif isinstance(msg, IntentState):
            event = IntentChange(received, msg.intent, msg.previous, msg.reason)
        elif isinstance(msg, RobotOutput) and msg.speed >= 0:  # a pending resume waits for it
            self.loop.on_motion(msg.speed, math.hypot(msg.vx, msg.vy))
        said = voice_event(event, self.inputs) if event is not None else None
        if said is not None:
            self.loop.on_arbiter(said)

    def _watch_dog(self, now: float) -> None:
        seen = self.peers.get("dog")
        if seen is None:
            return
        gone = now - seen > self.cfg.health.heartbeat_timeout_s
        if gone and not self.robot_gone:
            self.loop.on_arbiter(ArbiterEvent(now, ArbiterEventKind.ROBOT_LOST, True,
                                              "dog node silent"))
            self.notes.append("dog node silent")
        elif not gone and self.robot_gone:
            self.loop.on_arbiter(ArbiterEvent(now, ArbiterEventKind.ROBOT_BACK, False,
                                              "dog node heard again"))
            self.notes.append("dog node back")
        self.robot_gone = gone

    def step(self, now: float) -> None:
        for msg, received in self.drain():
            self._handle(msg, received)
        self._watch_dog(now)
        frame = self.readers["voice"].take()
        if frame is not None:
            if frame.color is not None:
                self.loop.push_color(frame.color)
            self.loop.step(frame.depth)
        self.loop.poll()

    def _on_output(self, output: VoiceOutput) -> None:
        """The loop's observer, on the node's thread: an utterance started is published at
        once; hazard onsets and the model's latency are noted for health."""
        if isinstance(output, SpeechStarted):
            self.spoken.append(output.text)
            self.publish(self.topics.narration, Narration(
                text=output.text[:500], priority=int(output.priority), reason=output.reason))
        elif isinstance(output, Triggered):
            self.hazards += 1
            self.last_hazard_at = self.clock()
        elif isinstance(output, Described) and output.by_model:
            self.vlm_latency_ms = round(output.latency_s * 1e3, 1)

    def health(self, now: float) -> Health:
        h = super().health(now)
        h.vlm_latency_ms = self.vlm_latency_ms
        return h

    def close(self) -> None:
        super().close()
        self.loop.close()


def run(nodes: list[Node], rate_hz: float, stop: threading.Event,
        clock: Callable[[], float] = time.monotonic) -> None:
    """Step every node at `rate_hz`, and at once when an urgent message (a brake, an e-stop)
    arrives, until `stop` is set. An exception in a step propagates (the caller's `finally`
    closes the nodes: the dog's driver sends StopMove)."""
    period = 1.0 / rate_hz
    wake = threading.Event()
    for node in nodes:
        node.wake = wake
        node.start()
    next_at = clock()
    while not stop.is_set():
        wake.clear()
        for node in nodes:
            t0 = time.perf_counter()
            now = clock()
            node.step(now)
            node.maybe_health(now)
            node.timer.add(time.perf_counter() - t0)
        now = clock()
        if now >= next_at:
            next_at += period
            if next_at < now:
                next_at = now + period  # overran: do not try to catch up in a burst
        wake.wait(max(0.0, next_at - clock()))
