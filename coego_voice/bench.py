"""`coego bench`: the latency figures that matter on the robot's CPU, against their targets.

- `sentinel_ms`: median time of the trigger on an 848x480 z16 frame with an obstacle at 1 m
  (the trigger path); `sentinel_clear_ms` the same on bare floor.
- `sentinel_vs_roi_copy`: `sentinel_ms` over the time to copy the ROI's bytes, same run.
- `urgent_audio_ms`: a new hazard's frame in -> its cached warning audio handed to the sink.
- `fresh_tts_ms`: a new 10-word sentence synthesized by pyttsx3/espeak-ng (median).
- `robot_branch_ms`: an 848x480 z16 frame -> points, costmap, inflation, APF, admittance ->
  v_APF (median, a box in the repulsion's reach); `robot_branch_escape_ms` the same while the
  escape's search runs every frame (a wall dead ahead).
- `human_branch_ms`: a 256x192 float32 phone frame + gravity -> hazard, zone, v_human (median,
  a head-height lamp in the corridor).
- `arbiter_us`: one arbiter decision (`tick`) with three live inputs (median, microseconds).
- `render_robot_ms`, `render_phone_ms`: the simulator's ray caster plus sensor model, one
  frame of each camera in the hallway (median).
- `sim_realtime_factor`: simulated seconds per wall second of one 60-s `coego_fused` trial
  (less if it reaches the goal sooner), both cameras at their default rates and resolutions;
  scipy's graph search, which a process's first trial imports, is loaded before the clock
  starts (a start-up cost, paid once by `coego sim` for all its trials).
- `zenoh_override_ms_p50`, `_p99`: a phone command published over Zenoh on loopback -> the
  dog node's arbiter output handed to the robot (the node's loop wakes on an override).
- `scheduler_us`: one cue submitted to the speech scheduler with a description playing and
  cues queued: the enqueue and the dispatch decision (median, microseconds).
- `earcon_ready_ms`: an override from the arbiter into the voice loop -> its earcon handed to
  the sink (median; the narrator's decision and the log line included).
- `bargein_ms`: an urgent cue submitted (the arbiter's override) while a description plays
  -> the first sample of the cue in the output stream (median of 10), through the
  sounddevice sink's callback stream: the real default device where there is one, else
  `PacedStream`, which pulls 256-frame blocks at real time (`bargein_device` says which).

A part that a group of figures needs and that cannot be made here (the speech synthesizer,
an audio sink for the barge-in, Eclipse Zenoh) leaves that group's figures missing, with the
reason, and the rest measured: in `--json` a missing figure is `{"value": null, "missing":
REASON}` (a timed one keeps its `unit` and `target`, with `"ok": null`), in the text one line
per figure, `missing: REASON`. Missing figures are no failure: the exit status is 0 when the
bench ran, 2 when a measurement itself failed. `--quick` takes a few repetitions of each
figure and a 5-s trial: every figure, noisier, in seconds (a smoke check, not a measurement).

Example:
    coego bench --json
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import statistics
import sys
import time

from coego_nav.arbiter import Arbiter
from coego_nav.bus import BusConfig, ZenohBus
from coego_nav.config import ConfigError, NavConfig
from coego_nav.depth import DepthFrame
from coego_nav.geometry import CameraMount
from coego_nav.messages import Twist, VelocityCommand
from coego_nav.raycast import K_D435, render, to_z16
from coego_nav.reactive import K_PHONE, PhoneBranch
from coego_nav.robot_branch import RobotBranch
from coego_nav.sim.render import Renderer
from coego_nav.sim.scene import hallway
from coego_nav.sources.mock import MockCamera, phone_camera_spec, robot_camera_spec
from coego_nav.sources.registry import make_source
from coego_nav.wire import Command, Encoder
from coego_voice.arguments import OneLineParser
from coego_voice.audio import Audio, AudioUnavailable, NullSink
from coego_voice.config import SentinelConfig, load_config
from coego_voice.daemon.config import load_daemon_config
from coego_voice.daemon.nodes import DogNode
from coego_voice.daemon.nodes import run as run_nodes
from coego_voice.daemon.robots import DryRunRobot
from coego_voice.loop import VoiceLoop
from coego_voice.messages import ArbiterEvent, ArbiterEventKind, Priority, Utterance
from coego_voice.outputs import MemoryLog, SpeechStarted
from coego_voice.scheduler import SpeechScheduler
from coego_voice.sentinel import Sentinel
from coego_voice.sounddevice_sink import PacedStream, SoundDeviceSink
from coego_voice.study.trial import run_trial
from coego_voice.tts import TTSError, make_synthesizer
from coego_voice.vlm.base import GeometricDescriber

VLM_TARGETS = {"vlm_ttft_ms": 400.0, "vlm_decode_tok_s": 30.0, "vlm_describe_ms": 800.0}
TARGETS = {"sentinel_ms": 0.3, "sentinel_vs_roi_copy": 4.0, "urgent_audio_ms": 30.0,
           "fresh_tts_ms": 100.0, "robot_branch_ms": 4.0, "human_branch_ms": 0.5,
           "arbiter_us": 20.0, "sim_realtime_factor": 3.0, "zenoh_override_ms_p50": 2.0,
           "scheduler_us": 50.0, "bargein_ms": 30.0, "earcon_ready_ms": 5.0}
ALL_TARGETS = {**TARGETS, **VLM_TARGETS}  # the VLM's with --vlm
AT_LEAST = {"sim_realtime_factor", "vlm_decode_tok_s"}  # a target that is a floor
LABELS = {"bargein_device", "vlm_providers"}  # figures that are a word, not a number
SPEECH_FIGURES = ("urgent_audio_ms", "fresh_tts_ms")
BARGEIN_FIGURES = ("bargein_ms", "bargein_device")
ZENOH_FIGURES = ("zenoh_override_ms_p50", "zenoh_override_ms_p99")
VLM_FIGURES = ("vlm_providers", "vlm_vision_ms", "vlm_ttft_ms", "vlm_decode_tok_s",
               "vlm_describe_ms", "loop_p99_ms", "loop_p99_during_vlm_ms")


class Missing(Exception):
    """A part that `figures` need cannot be made here: they are reported missing, with
    `reason`, and the rest of the bench goes on."""

    def __init__(self, figures: tuple[str, ...], reason: str):
        super().__init__(reason)
        self.figures, self.reason = tuple(figures), reason


def _need(figures: tuple[str, ...], part: str, make, unavailable: tuple[type, ...]):
    """`make()`, or `Missing(figures, "no PART: why")` when it raises one of `unavailable`
    (what the part raises when its library, device or engine is not there)."""
    try:
        return make()
    except unavailable as exc:
        raise Missing(figures, f"no {part}: {exc}") from exc


def bench_sentinel(repeat: int = 1000) -> dict:
    mount = CameraMount(height=0.4, pitch=math.radians(10))
    near = DepthFrame.from_array(to_z16(render(K_D435, mount, [((1.0, -0.2, 0.0),
                                                               (1.4, 0.2, 0.8))])), K_D435, 0.0)
    floor = DepthFrame.from_array(to_z16(render(K_D435, mount)), K_D435, 0.0)
    sentinel = Sentinel(SentinelConfig(), mount)
    assert sentinel.measure(near).distance is not None  # the path measured is the trigger path
    tab = sentinel.tables(near)
    roi_full = near.data[tab.rows.start:tab.rows.stop, tab.cols]
    sentinel.measure(floor)
    # interleaved, so a busy moment of the machine weighs on the three figures alike
    trig_s, clear_s, copy_s = [], [], []
    for _ in range(repeat):
        for fn, out in ((lambda: sentinel.measure(near), trig_s),
                        (lambda: sentinel.measure(floor), clear_s),
                        (roi_full.copy, copy_s)):
            t0 = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t0)
    trig, clear, copy = (statistics.median(t) * 1e3 for t in (trig_s, clear_s, copy_s))
    return {"sentinel_ms": trig, "sentinel_clear_ms": clear, "roi_copy_ms": copy,
            "sentinel_vs_roi_copy": trig / copy}


def bench_speech(tts_kind: str = "pyttsx3", repeat: int = 10) -> dict:
    # TTSError: no engine (espeak-ng missing); ImportError: no pyttsx3; OSError includes
    # TimeoutError: the engine never came up
    synth = _need(SPEECH_FIGURES, "speech synthesizer", lambda: make_synthesizer(tts_kind),
                  (TTSError, ImportError, OSError, concurrent.futures.TimeoutError))
    # a box at leg height: its close-range cue is spoken at `detailed` (the cached path)
    config = load_config(None, {"narration": {"verbosity": "detailed"}})
    mount = config.mount.to_mount()
    near = to_z16(render(K_D435, mount, [((0.45, -0.2, 0.0), (0.8, 0.2, 0.8))]))
    urgent = []
    for i in range(repeat):
        loop = VoiceLoop(config, GeometricDescriber(), synth, NullSink())
        for k in range(config.sentinel.debounce_frames):
            outputs = loop.step(DepthFrame.from_array(near, K_D435, float(k)))
        (speak,) = [o for o in outputs if isinstance(o, SpeechStarted)]
        assert speak.cached, "urgent cue was not served from the cache"
        urgent.append(speak.audio_ready_ms)
    words = ("chair box door lamp branch table bag bike pole sign cart bench step wall "
             "plant barrier").split()
    fresh = []
    for i in range(repeat):
        sentence = " ".join(words[(i + j) % len(words)] for j in range(10))
        t0 = time.perf_counter()
        synth.synthesize(sentence)
        fresh.append((time.perf_counter() - t0) * 1e3)
    synth.close()
    return {"urgent_audio_ms": statistics.median(urgent), "fresh_tts_ms": statistics.median(fresh)}


def bench_narration(repeat: int = 2000, earcons: int = 200) -> dict:
    """The scheduler's decision and an earcon's way to the sink (a null sink, always there)."""
    import numpy as np

    second = Audio(np.zeros(22050, np.int16), 22050)
    cues = [Utterance(0.0, f"Cue {k}.", Priority(1 + k % 3), key=f"k{k % 4}", ttl_s=1e9)
            for k in range(8)]
    times = []
    for i in range(repeat):
        if i % len(cues) == 0:  # a fresh speaker: a description playing, nothing queued
            scheduler = SpeechScheduler(clock=lambda: 0.0)
            scheduler.submit(Utterance(0.0, "Chair, one metre ahead.", Priority.DESCRIPTION),
                             second)
        cue = cues[i % len(cues)]  # queued, replacing, or barging in, in turn
        t0 = time.perf_counter()
        scheduler.submit(cue, second)
        times.append(time.perf_counter() - t0)
    out = {"scheduler_us": statistics.median(times) * 1e6}
    t = [0.0]
    events = MemoryLog()  # the log line is part of the path timed
    loop = VoiceLoop.for_tests(clock=lambda: t[0], sink=NullSink(clock=lambda: t[0]),
                               observers=[events])
    ready = []
    for i in range(earcons):
        events.clear()
        t[0] += 3.0  # each override a new one, past the earcon's repeat window
        event = ArbiterEvent(t[0], ArbiterEventKind.OVERRIDE_STARTED, i % 2 == 0, "bench",
                             "left", "legs")  # felt: an earcon, no words
        t0 = time.perf_counter()
        loop.on_arbiter(event)
        ready.append((time.perf_counter() - t0) * 1e3)
        assert loop.counters["earcons"] == i + 1, "the override gave no earcon"
        loop.on_arbiter(ArbiterEvent(t[0], ArbiterEventKind.OVERRIDE_ENDED))
    loop.close()
    out["earcon_ready_ms"] = statistics.median(ready)
    return out


def _bargein_sink() -> tuple[SoundDeviceSink, str]:
    """The sounddevice sink on the default device, else on a stream paced at real time;
    `AudioUnavailable` when neither can be made."""
    try:
        return SoundDeviceSink(), "default"
    except AudioUnavailable:
        return SoundDeviceSink(stream_factory=PacedStream), "paced"


def bench_bargein(trials: int = 10) -> dict:
    """An urgent cue cutting a description, timed to its first sample in the stream."""
    sink, device = _need(BARGEIN_FIGURES, "audio sink", _bargein_sink, (AudioUnavailable,))
    first: dict[int, float] = {}
    sink.on_block = lambda tokens, _t: first.update(
        {tok: time.perf_counter() for tok in tokens if tok not in first})
    config = load_config(None, {"narration": {"verbosity": "detailed"}})
    near = to_z16(render(K_D435, config.mount.to_mount(), [((0.9, -0.2, 0.0), (1.3, 0.2, 0.8))]))
    loop = VoiceLoop.for_tests(config, sink=sink, observers=())
    latencies = []
    try:
        for i in range(trials):
            loop.end_scene(time.monotonic())
            loop.narrator.update_settings(cooldown_s=0.0, verbosity="detailed",
                                          max_words_per_minute=1000)
            for _ in range(config.sentinel.debounce_frames + 1):
                loop.step_array(near, K_D435, time.monotonic())
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and not loop.scheduler.busy:  # after the gap
                time.sleep(0.01)
                loop.poll()
            time.sleep(0.1)  # the description plays
            assert loop.scheduler.playing is not None, "no description playing to barge in on"
            loop.narrator.update_settings(verbosity="normal")  # the product's default cue
            t0 = time.perf_counter()
            outputs = loop.on_arbiter(ArbiterEvent(
                time.monotonic(), ArbiterEventKind.OVERRIDE_STARTED, True, "bench",
                ("left", "right")[i % 2], "head"))
            (urgent,) = [o for o in outputs if isinstance(o, SpeechStarted)]
            deadline = time.perf_counter() + 1.0
            while urgent.token not in first and time.perf_counter() < deadline:
                time.sleep(0.001)
            if urgent.token in first:
                latencies.append((first[urgent.token] - t0) * 1e3)
            loop.on_arbiter(ArbiterEvent(time.monotonic(), ArbiterEventKind.OVERRIDE_ENDED))
            deadline = time.monotonic() + 5.0
            while loop.scheduler.busy and time.monotonic() < deadline:  # the cue ends
                time.sleep(0.02)
                loop.poll()
    finally:
        loop.close()
    if len(latencies) < trials // 2:
        raise RuntimeError(f"barge-in bench: only {len(latencies)} of {trials} cues sounded")
    return {"bargein_ms": statistics.median(latencies), "bargein_device": device}


def bench_nav(repeat: int = 300) -> dict:
    cfg = NavConfig()
    mount = CameraMount(height=0.4, pitch=math.radians(10))
    # a box ahead and to the left, inside the repulsion's reach, the goal nearing as if the
    # robot walked toward it: the field's ordinary path
    z = to_z16(render(K_D435, mount, [((0.6, 0.3, 0.0), (1.2, 0.8, 0.8))]))
    frames = iter([DepthFrame.from_array(z, K_D435, i / 30) for i in range(repeat)])
    robot, goals = RobotBranch(cfg, mount), iter(range(repeat))
    robot_ms = _median_ms(lambda: robot.process(next(frames), (12.0 - next(goals) * 0.02, 0.0)),
                          repeat)
    assert robot.planner.escapes == 0, "the robot-branch figure must time the plain field"
    # a wall dead ahead: the escape's short-horizon search runs every frame
    wall = to_z16(render(K_D435, mount, [((0.55, -0.6, 0.0), (0.7, 0.6, 0.8))]))
    frames = iter([DepthFrame.from_array(wall, K_D435, i / 30) for i in range(repeat)])
    robot = RobotBranch(cfg, mount)
    escape_ms = _median_ms(lambda: robot.process(next(frames), (3.0, 0.0)), repeat)
    phone = PhoneBranch(cfg)
    lamp = ((1.2, -0.3, 1.45), (1.5, 0.3, 1.7))
    pz = render(K_PHONE, CameraMount(height=cfg.user.chest_height), [lamp], max_range=4.0)
    pframes = iter([DepthFrame.from_array(pz, K_PHONE, i / 60) for i in range(repeat)])
    human_ms = _median_ms(lambda: phone.process(next(pframes), (0.0, 9.81, 0.0), 1.0), repeat)
    arb = Arbiter(cfg.arbiter)
    ticks = []
    for i in range(10 * repeat):  # submits are the inputs' cost; the decision is the tick
        t = i * 0.02
        for source in ("apf", "teleop", "phone"):
            arb.submit(VelocityCommand(t, source, Twist(0.5, 0.0, 0.1), source != "teleop"), t)
        t0 = time.perf_counter()
        arb.tick(t)
        ticks.append(time.perf_counter() - t0)
    return {"robot_branch_ms": robot_ms, "robot_branch_escape_ms": escape_ms,
            "human_branch_ms": human_ms, "arbiter_us": statistics.median(ticks) * 1e6}


def bench_sim(sim_seconds: float = 60.0, renders: int = 60) -> dict:
    import scipy.sparse.csgraph  # noqa: F401  (start-up, not simulation: see the docstring)


    scene = hallway(0)
    renderer = Renderer(scene)
    out = {}
    for name, spec, pose in (("render_robot_ms", robot_camera_spec(), (3.0, 0.0, 0.0)),
                             ("render_phone_ms", phone_camera_spec(1.3), (2.1, -0.3, 0.0))):
        cam = MockCamera(scene, spec, pose=lambda p=pose: p, renderer=renderer)
        cam.connect()
        out[name] = _median_ms(cam.read, renders)
    t0 = time.perf_counter()
    result = run_trial("coego_fused", 0, max_time=sim_seconds, keep_trace=False)
    out["sim_realtime_factor"] = result.sim_time_s / (time.perf_counter() - t0)
    return out


def bench_zenoh(trials: int = 300) -> dict:
    """Phone publish -> arbiter output over Zenoh on loopback, through the dog node as it
    runs: its subscriber queues and wakes the loop, which decodes, submits, ticks, guards and
    hands the twist to the robot. Trials alternate brake and sidestep, so every one changes
    the output without waiting out the arbiter's hold."""
    import socket
    import tempfile
    import threading
    from pathlib import Path


    class Stopwatch(DryRunRobot):
        def __init__(self):
            super().__init__(keep=10)
            self.expect, self.hit, self.done = None, 0.0, threading.Event()

        def move(self, vx, vy, wz):
            if self.expect is not None and self.expect(vx, vy):
                self.hit, self.expect = time.perf_counter(), None
                self.done.set()

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    folder = Path(tempfile.mkdtemp(prefix="coego-bench-"))
    room = folder / "room.json"
    room.write_text(json.dumps({"name": "room", "start": [0.6, 0.0, 0.0], "goal": [7.0, 0.0],
                                "solids": []}))
    cfg = load_daemon_config(None, {
        "bus": {"type": "zenoh", "mode": "router", "listen": [endpoint]},
        "robot_camera": {"type": "sim", "scene": str(room), "rate_hz": 15.0},
        "health": {"file": ""}})
    # ConfigError: no Eclipse Zenoh installed, or a session it cannot open
    dog_bus = _need(ZENOH_FIGURES, "Zenoh bus", lambda: ZenohBus(cfg.bus), (ConfigError,))
    try:
        phone_bus = _need(ZENOH_FIGURES, "Zenoh bus", lambda: ZenohBus(BusConfig(
            type="zenoh", connect=[endpoint])), (ConfigError,))
    except Missing:
        dog_bus.close()
        raise
    robot = Stopwatch()
    dog = DogNode(cfg, dog_bus, make_source(cfg.robot_camera, "robot"), robot)
    stop = threading.Event()
    loop = threading.Thread(target=run_nodes, args=([dog], cfg.rate_hz, stop), daemon=True)
    loop.start()
    enc = Encoder("human")
    latencies = []
    try:
        deadline = time.monotonic() + 10
        while dog.readers["robot"].frames == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # the session is matched, the camera fresh
        for i in range(trials + 10):
            evade = i % 2 == 1
            robot.done.clear()
            robot.expect = (lambda vx, vy: vy > 0) if evade else \
                (lambda vx, vy: vx == 0.0 and vy == 0.0)
            cmd = Command(source="phone", vx=0.0, vy=0.25 if evade else 0.0, wz=0.0,
                          active=True, reason="bench")
            t0 = time.perf_counter()
            phone_bus.publish("coego/cmd/phone", enc.encode(cmd))
            if robot.done.wait(1.0) and i >= 10:  # the first ten warm the path up
                latencies.append((robot.hit - t0) * 1e3)
            time.sleep(0.005)
    finally:
        stop.set()
        loop.join(timeout=2)
        dog.close()
        phone_bus.close()
        dog_bus.close()
    if len(latencies) < trials // 2:
        raise RuntimeError(f"zenoh bench: only {len(latencies)} of {trials} overrides arrived")
    import numpy as np

    return {"zenoh_override_ms_p50": float(np.percentile(latencies, 50)),
            "zenoh_override_ms_p99": float(np.percentile(latencies, 99))}


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


UNITS = {"sentinel_vs_roi_copy": "x", "arbiter_us": "us", "sim_realtime_factor": "x",
         "scheduler_us": "us"}


def _unit(name: str) -> str:
    if name.startswith("vlm_decode_tok_s"):
        return "tok/s"
    if name.startswith("vlm_prompt_tokens"):
        return "tokens"
    return UNITS.get(name, "ms")


def bench_vlm_group(quick: bool) -> dict:
    """`coego bench --vlm`: the VLM back-ends on SmolVLM-256M's architecture, and the dog
    node's loop while a describe runs (`coego_voice.vlm.clock`); torch and transformers are
    needed to build the model once."""
    def make():
        import onnxruntime  # noqa: F401
        import torch  # noqa: F401
        import transformers  # noqa: F401

    _need(VLM_FIGURES, "VLM back-end", make, (ImportError,))
    from coego_voice.vlm.clock import bench_vlm, loop_during_vlm

    figures = bench_vlm(repeat=2 if quick else 5)
    figures.update(loop_during_vlm(frames=30 if quick else 150))
    return figures


def run(tts_kind: str = "pyttsx3", quick: bool = False, vlm: bool = False) -> dict:
    """Every figure, by name: `{"value", "unit", "target", "ok"}` (a label: `{"value"}`),
    or, where a part it needs is missing, `"value": None` and `"missing"`, the reason."""
    q = quick
    groups = (lambda: bench_sentinel(50 if q else 1000),
              lambda: bench_nav(30 if q else 300),
              lambda: bench_speech(tts_kind, 3 if q else 10),
              lambda: bench_narration(200 if q else 2000, 20 if q else 200),
              lambda: bench_bargein(3 if q else 10),
              lambda: bench_sim(5.0 if q else 60.0, 5 if q else 60),
              lambda: bench_zenoh(20 if q else 300))
    if vlm:
        groups += (lambda: bench_vlm_group(q),)
    figures: dict = {}
    for group in groups:
        try:
            figures.update(group())
        except Missing as missing:
            figures.update(dict.fromkeys(missing.figures, missing))
    out = {}
    for name, value in figures.items():
        if isinstance(value, Missing):
            entry = {"value": None, "missing": value.reason}
            if name not in LABELS:
                entry["unit"] = _unit(name)
                if name in ALL_TARGETS:
                    entry.update(target=ALL_TARGETS[name], ok=None)
            out[name] = entry
            continue
        if isinstance(value, str):  # a label, e.g. which device a figure was measured on
            out[name] = {"value": value}
            continue
        entry = {"value": round(value, 4), "unit": _unit(name)}
        target = ALL_TARGETS.get(name)
        if target is not None:
            entry.update(target=target, ok=value >= target if name in AT_LEAST else
                         value <= target)
        out[name] = entry
    return out


def main(argv=None) -> int:
    parser = OneLineParser(prog="coego bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--tts", choices=["pyttsx3", "fake"], default="pyttsx3")
    parser.add_argument("--quick", action="store_true",
                        help="a few repetitions and a 5-s trial: a smoke check, in seconds")
    parser.add_argument("--vlm", action="store_true",
                        help="also time the VLM back-ends on a random model of SmolVLM-256M's "
                             "architecture (built once into ~/.cache/coego, ~1.3 GB, a few "
                             "minutes; needs the vlm extra) and the dog node's loop meanwhile")
    args = parser.parse_args(argv)
    try:
        figures = run(args.tts, args.quick, args.vlm)
    except Exception as exc:
        print(f"coego bench: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(figures))
        return 0
    for name, f in figures.items():
        if "missing" in f:
            print(f"{name:22s} missing: {f['missing']}")
            continue
        if isinstance(f["value"], str):
            print(f"{name:22s} {f['value']:>10s}")
            continue
        sign = ">=" if name in AT_LEAST else "<="
        target = f" (target {sign} {f['target']}: {'ok' if f['ok'] else 'MISSED'})" \
            if "target" in f else ""
        print(f"{name:22s} {f['value']:10.4f} {f['unit']}{target}")
    return 0
