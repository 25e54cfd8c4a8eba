"""`coego daemon`, `coego node ROLE` and `coego status`: build the nodes from the config, run
them until SIGTERM/SIGINT (or `--duration`), and stop the robot on every way out.

Example:
    coego daemon --config scripts/go2.toml --record /var/lib/coego/run.mcap
    coego node human --config phone.toml        # on the phone side, over Zenoh
    coego status --config phone.toml
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from pathlib import Path

from coego_nav.bus import Bus, Topics, make_bus
from coego_nav.config import ConfigError
from coego_nav.sources import SourceError
from coego_nav.sources.registry import make_source
from coego_nav.sources.sim import SimSource
from coego_nav.wire import Decoder, Health
from coego_voice.arguments import OneLineParser
from coego_voice.daemon.config import DaemonConfig, load_daemon_config
from coego_voice.daemon.intents import KeyboardIntents
from coego_voice.daemon.logs import setup_logging
from coego_voice.daemon.nodes import DogNode, HumanNode, Node, VoiceNode, health_dict, run
from coego_voice.daemon.recorder import Recorder
from coego_voice.daemon.robots import RobotError, SimRobotBackend, make_robot
from coego_voice.loop import VoiceLoop

log = logging.getLogger("coego.daemon")
ROLES = ("dog", "human", "voice")


def build_voice_loop(cfg: DaemonConfig, tts: str = "pyttsx3", sink: str | None = None,
                     notice=print):
    """The voice loop of the config: its describer (geometric when no weights, said once),
    pyttsx3 (tones when it cannot start, said once), the configured sink."""
    return VoiceLoop.from_config(cfg.voice, tts=tts, sink=sink, notice=notice)


def build_nodes(cfg: DaemonConfig, roles, bus: Bus, tts: str = "pyttsx3",
                sink: str | None = None, notice=print, keys: bool = False) -> list[Node]:
    """The nodes for `roles`, their cameras and robot from the config; `keys`: the human
    node reads the handler's intents from stdin."""
    topics = Topics(cfg.bus.prefix)
    key = cfg.bus.key()

    def camera(camera_cfg, role: str):
        # a bus camera decodes with the bus's key: tagged frames are not "malformed"
        return make_source(camera_cfg, role, bus, topics, Decoder(key, cfg.bus.max_age_s))

    nodes: list[Node] = []
    for role in roles:
        if role == "dog":
            cam = camera(cfg.robot_camera, "robot")
            robot = make_robot(cfg.robot)
            if isinstance(robot, SimRobotBackend) and isinstance(cam, SimSource):
                c = cfg.robot_camera  # the camera rides on the simulated body
                robot.body.x, robot.body.y, robot.body.yaw = c.x, c.y, math.radians(c.yaw_deg)
                cam.follow(robot.pose)
            nodes.append(DogNode(cfg, bus, cam, robot))
        elif role == "human":
            nodes.append(HumanNode(cfg, bus, camera(cfg.phone_camera, "phone"),
                                   keyboard=KeyboardIntents() if keys else None))
        elif role == "voice":
            nodes.append(VoiceNode(cfg, bus, camera(cfg.voice_camera, "voice"),
                                   build_voice_loop(cfg, tts, sink, notice)))
        else:
            raise ConfigError(f"unknown node {role!r}; known: {', '.join(ROLES)}")
    return nodes


def serve(cfg: DaemonConfig, roles, record: Path | None = None, duration: float | None = None,
          tts: str = "pyttsx3", sink: str | None = None, keys: bool = False) -> int:
    """Run `roles` until a signal or `duration`; 0 on a clean stop, 1 if the loop crashed."""
    bus = make_bus(cfg.bus)
    nodes: list[Node] = []
    recorder = None
    stop = threading.Event()

    def on_signal(signum, _frame) -> None:
        log.info("%s: stopping", signal.Signals(signum).name)
        stop.set()

    # SIGHUP and SIGQUIT too (a closed terminal, Ctrl-backslash): every way out stops it
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(sig, on_signal)
    status = 0
    try:
        nodes = build_nodes(cfg, roles, bus, tts, sink, notice=log.warning, keys=keys)
        if record is not None:
            recorder = Recorder(record, bus, Topics(cfg.bus.prefix), cfg.bus.key())
        if duration:
            threading.Timer(duration, stop.set).start()
        log.info("running %s on the %s bus", "+".join(roles), cfg.bus.type)
        run(nodes, cfg.rate_hz, stop)
    except Exception:
        log.exception("the loop crashed; stopping the robot")
        status = 1
    finally:
        for node in nodes:  # the dog first: StopMove before anything slow
            try:
                node.close()
            except Exception:
                log.exception("closing %s failed", node.role)
        if recorder is not None:
            recorder.close()
        bus.close()
    return status


def _parser(prog: str, doc: str) -> argparse.ArgumentParser:
    parser = OneLineParser(prog=prog, description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, help="daemon TOML (the dog's: scripts/go2.toml; "
                                                    "the user's side: scripts/phone.toml)")
    return parser


def _run_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--record", type=Path, metavar="OUT.mcap",
                        help="record depth, colour, commands, hazards, events and narration")
    parser.add_argument("--duration", type=_seconds, help="stop after this many seconds")
    parser.add_argument("--tts", choices=["pyttsx3", "fake"], default="pyttsx3",
                        help="speech synthesizer (fake: tones)")
    parser.add_argument("--sink", choices=["auto", "sounddevice", "wav", "null"],
                        help="where speech goes (default: the config's audio.sink)")
    parser.add_argument("--log-format", choices=["text", "json"], default="text")
    parser.add_argument("--log-level", default="info", type=str.lower,
                        choices=["debug", "info", "warning", "error"])


def _seconds(text: str) -> float:
    """A positive, finite number of seconds (argparse type: a clear error otherwise)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text}")
    return value


def _start(args, roles) -> int:
    setup_logging(args.log_format, args.log_level)
    try:
        cfg = load_daemon_config(args.config)
        return serve(cfg, roles, args.record, args.duration, args.tts, args.sink,
                     getattr(args, "keys", False))
    except (ConfigError, SourceError, RobotError) as exc:
        print(f"coego: {exc}", file=sys.stderr)
        return 2


def daemon_main(argv=None) -> int:
    """`coego daemon`: every node in one process on the in-process bus."""
    parser = _parser("coego daemon", "All three nodes (dog, human, voice) in one process, the "
                                     "default on the Go2.\n\n" + __doc__)
    _run_args(parser)
    parser.add_argument("--keys", action="store_true",
                        help="read the handler's intents from the keyboard, one per line: "
                             "f forward, l left, r right (at the next opening), s stop")
    args = parser.parse_args(argv)
    return _start(args, ROLES)


def node_main(argv=None) -> int:
    """`coego node ROLE`: one node, talking to the others over the configured bus."""
    parser = _parser("coego node", "One node per device, over Zenoh ([bus] type = 'zenoh').\n\n"
                     "  dog    robot camera, APF, arbiter, the Go2 (on the robot)\n"
                     "  human  phone camera, brake/evade override (on the user's side)\n"
                     "  voice  hazard narration (where the speaker is)")
    parser.add_argument("role", choices=ROLES)
    parser.add_argument("--keys", action="store_true",
                        help="human node: read the handler's intents from the keyboard, one "
                             "per line: f forward, l left, r right (at the next opening), "
                             "s stop")
    _run_args(parser)
    args = parser.parse_args(argv)
    if args.keys and args.role != "human":
        parser.error("--keys is for the human node (the phone side)")
    return _start(args, (args.role,))


def status_main(argv=None) -> int:
    """`coego status`: the latest health of each node (bus for Zenoh, else the health file)."""
    parser = _parser("coego status", "Print the latest health message of each node.")
    parser.add_argument("--wait", type=float, default=10.0,
                        help="longest to listen on the bus, in seconds; it returns as soon as "
                             "every node (dog, human, voice) has reported (default 10: a client "
                             "that has just joined can take several seconds to hear a busy node)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.wait) and args.wait >= 0):
        print(f"coego status: --wait must be a number of seconds >= 0, got {args.wait}",
              file=sys.stderr)
        return 2
    try:
        cfg = load_daemon_config(args.config)
        found = _health_from_bus(cfg, args.wait) if cfg.bus.type == "zenoh" else \
            _health_from_files(cfg)
    except ConfigError as exc:
        print(f"coego status: {exc}", file=sys.stderr)
        return 2
    if not found:
        where = "on the bus" if cfg.bus.type == "zenoh" else f"in {cfg.health.file}"
        print(f"coego status: no health message {where}; is a node running?", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(found, indent=1))
        return 0
    print(format_health(found))
    why = f"not heard within {args.wait:g} s" if cfg.bus.type == "zenoh" else "no health file"
    for role in ROLES:
        if role not in found:  # a node that is down, or one this deployment does not run
            print(f"{role}: {why}")
    return 0


def _health_from_files(cfg: DaemonConfig) -> dict:
    found = {}
    for role in ROLES:
        path = Path(cfg.health.file.format(node=role))
        try:
            h = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        h["age_s"] = round(time.time() - path.stat().st_mtime, 1)
        found[h.get("node", role)] = h
    return found


def _health_from_bus(cfg: DaemonConfig, wait: float) -> dict:
    start = time.monotonic()
    bus = make_bus(cfg.bus.as_client(connect_timeout_s=max(wait, 0.5)))  # --wait bounds it all
    decoder, found = Decoder(cfg.bus.key()), {}

    def on(topic, data):
        msg = decoder.decode(data)
        if isinstance(msg, Health):
            found[msg.node] = {**health_dict(msg), "age_s": 0.0}

    try:
        bus.subscribe(Topics(cfg.bus.prefix).health("*"), on)
        deadline = start + wait
        while not set(ROLES) <= set(found) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        bus.close()
    return found


def format_health(found: dict) -> str:
    lines = []
    for node, h in sorted(found.items()):
        lines.append(f"{node}: up {h['uptime_s']:.0f} s, rss {h['rss_mb']:.0f} MB, "
                     f"report {h.get('age_s', 0):.1f} s old"
                     + (f", arbiter on {h['selected']}" if h.get("selected") else "")
                     + (f", VLM {h['vlm_latency_ms']:.0f} ms" if h.get("vlm_latency_ms", -1)
                        >= 0 else ""))
        for name, s in h.get("sources", {}).items():
            lines.append(f"  camera {name}: {s['rate_hz']:.1f} Hz, last frame {s['age_s']} s "
                         f"ago, {s['frames']} frames, {s['dropped']} dropped, "
                         f"{s['errors']} errors")
        if h.get("loop_ms"):
            lp = h["loop_ms"]
            lines.append(f"  loop: p50 {lp['p50_ms']} ms, p99 {lp['p99_ms']} ms, "
                         f"max {lp['max_ms']} ms")
        if h.get("rejected"):
            lines.append(f"  rejected: {h['rejected']}")
        for note in h.get("notes", []):
            lines.append(f"  note: {note}")
    return "\n".join(lines)
