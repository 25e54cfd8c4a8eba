"""The nodes as separate processes over Zenoh on loopback (127.0.0.1 only), bounded in time.

The dog node drives the fake Go2 SDK (tests/fakes, on its PYTHONPATH), which logs every
SportClient call to a file; the dog is the router, the other nodes and the test's observer
(authenticated, on the bus like them) its clients.
One scenario, in order: APF drives -> a forged brake is ignored (unauthenticated: never
delivered; authenticated but unsigned: counted) -> the human node's brake stops the robot ->
`coego status` reads every node's health over the bus -> killing the human node mid-brake
leaves the robot standing until the handler's intent hands control back to APF -> killing
the dog node with SIGTERM sends StopMove, and the voice node tells the user.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from coego_nav.bus import BusConfig, ZenohBus  # noqa: E402
from coego_nav.wire import (  # noqa: E402
    Command, Decoder, Encoder, Estop, Health, Intent, Narration, RobotOutput,
)
from daemon_world import daemon_toml  # noqa: E402

FAKES = Path(__file__).parent / "fakes"
KEY = "a-32-byte-shared-secret-for-test"
PASSWORDS = {"dog": "dog-pw", "human": "human-pw", "voice": "voice-pw", "observer": "obs-pw"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


class Rig:
    """Config files, the node processes, and an observer on the bus."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        (folder / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in PASSWORDS.items()))
        (folder / "bus.key").write_text(KEY)
        self.sdk_log = folder / "sport.jsonl"
        self.procs: dict[str, subprocess.Popen] = {}
        self.outputs: list[tuple[float, RobotOutput]] = []
        self.said: list[str] = []
        self.health: dict[str, Health] = {}

    def config(self, role: str) -> Path:
        common = f"""multicast_scouting = false
user = "{role}"
password_env = "COEGO_BUS_PASSWORD"
dictionary_file = "{self.folder / 'users.txt'}"
key_file = "{self.folder / 'bus.key'}"
"""
        where = (f'mode = "router"\nlisten = ["{self.endpoint}"]' if role == "dog" else
                 f'connect = ["{self.endpoint}"]')
        bus = f'[bus]\ntype = "zenoh"\n{where}\n{common}'
        sub = self.folder / role
        sub.mkdir(exist_ok=True)
        return daemon_toml(sub, bus=bus, robot='type = "go2"\ninterface = "lo"',
                           health_file=str(sub / "health-{node}.json"))

    def start(self, role: str, *extra: str) -> None:
        env = {**os.environ, "PYTHONPATH": f"{FAKES}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
               "COEGO_FAKE_SDK_LOG": str(self.sdk_log),
               "COEGO_BUS_PASSWORD": PASSWORDS[role]}
        log = (self.folder / f"{role}.log").open("w")
        self.procs[role] = subprocess.Popen(
            [sys.executable, "-m", "coego_voice.cli", "node", role, "--config",
             str(self.config(role)), "--tts", "fake", "--sink", "null", "--log-level",
             "warning", *extra], env=env, stdout=log, stderr=subprocess.STDOUT)

    def observe(self) -> None:
        os.environ["COEGO_TEST_OBSERVER_PW"] = PASSWORDS["observer"]
        cfg = BusConfig(type="zenoh", connect=[self.endpoint], user="observer",
                        password_env="COEGO_TEST_OBSERVER_PW",
                        dictionary_file=str(self.folder / "users.txt"),
                        key_file=str(self.folder / "bus.key"))
        self.bus = ZenohBus(cfg)
        decoder = Decoder(KEY.encode(), max_age_s=5.0)

        def on(topic, data):
            msg = decoder.decode(data)
            if isinstance(msg, RobotOutput):
                self.outputs.append((time.monotonic(), msg))
            elif isinstance(msg, Narration):
                self.said.append(msg.text)
            elif isinstance(msg, Health):
                self.health[msg.node] = msg

        self.bus.subscribe("coego/**", on)

    def selected_since(self, t0: float) -> set[str]:
        return {o.selected for t, o in self.outputs if t >= t0}

    def sport_calls(self) -> list[dict]:
        if not self.sdk_log.exists():
            return []
        return [json.loads(line) for line in self.sdk_log.read_text().splitlines() if line]

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}"
                         for p in self.folder.glob("*.log"))

    def close(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
        self.bus.close()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    rig = Rig(tmp_path_factory.mktemp("zenoh"))
    rig.start("dog")
    rig.observe()
    rig.start("voice", "--record", str(rig.folder / "voice.mcap"))
    yield rig
    rig.close()


def test_dog_node_drives_on_apf(rig):
    try:
        wait_for(lambda: any(o.selected == "apf" and o.vx > 0.05 for _, o in rig.outputs), 30,
                 "the dog node to drive on APF")
    except AssertionError:
        print(rig.logs())
        raise
    moves = [c for c in rig.sport_calls() if c["call"] == "Move"]
    assert rig.sport_calls()[0] == {**rig.sport_calls()[0], "call": "ChannelFactoryInitialize",
                                    "args": [0, "lo"]}
    assert moves and max(c["args"][0] for c in moves) > 0.05


def test_forged_messages_are_not_acted_on(rig):
    # 1. a session without credentials: the dog refuses its connection
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([rig.endpoint]))
    intruder = zenoh.open(conf)
    mallory = Encoder("human", key=KEY.encode())  # even correctly signed
    # 2. an authenticated peer without the signing key (stolen Wi-Fi credentials)
    unsigned = Encoder("human")
    t0 = time.monotonic()
    try:
        for _ in range(20):
            brake = Command(source="phone", vx=0.0, vy=0.0, wz=0.0, active=True, reason="x")
            intruder.put("coego/cmd/phone", mallory.encode(brake))
            intruder.put("coego/estop", mallory.encode(Estop(engaged=True)))
            rig.bus.publish("coego/cmd/phone", unsigned.encode(brake))
            time.sleep(0.05)
        time.sleep(0.5)
    finally:
        intruder.close()
    assert rig.selected_since(t0) == {"apf"}
    wait_for(lambda: rig.health.get("dog") and
             rig.health["dog"].rejected.get("bad_signature", 0) >= 20, 5,
             "the dog's health to count the unsigned messages")


def test_human_brake_stops_the_robot(rig):
    t0 = time.monotonic()
    rig.start("human")
    wait_for(lambda: any(o.selected == "phone" and o.braking for t, o in rig.outputs
                         if t >= t0), 30, "the phone's brake to reach the arbiter")
    stand = wait_for(lambda: [c for c in rig.sport_calls()
                              if c["call"] == "Move" and c["args"] == [0.0, 0.0, 0.0]], 5,
                     "a standing Move")
    assert stand
    # 10 s: once in a full run on a slow phase of 2 cores, 5 s was too short
    try:
        wait_for(lambda: any(s.startswith("Head-height obstacle") for s in rig.said), 10,
                 "the voice to warn of the lamp")
    except AssertionError:
        print("said:", rig.said, "\n", rig.logs())
        raise


def test_status_reads_every_node_over_the_bus(rig):
    # `coego status` is a client of the node it connects to, so it hears every node in one hop
    # through the dog (a router), with the voice node's config (connect) and with the dog's
    # (listen only: reached on this host); --wait 20 is a bound, it returns once all reported
    for role in ("voice", "dog"):
        env = {**os.environ, "COEGO_BUS_PASSWORD": PASSWORDS[role]}
        out = subprocess.run([sys.executable, "-m", "coego_voice.cli", "status", "--config",
                              str(rig.folder / role / "daemon.toml"), "--wait", "20"],
                             env=env, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        for line in ("dog: up", "human: up", "voice: up", "arbiter on phone", "camera robot:"):
            assert line in out.stdout, (role, out.stdout)
    # the voice node reads the dog's (HMAC-tagged) depth frames over Zenoh
    voice = rig.health["voice"]
    assert voice.sources["voice"]["frames"] > 0 and not voice.rejected, voice


def test_killing_the_human_node_mid_brake_holds_the_robot_until_the_handler_says(rig):
    """The phone died while its brake held the pair in front of the lamp: the robot's own
    camera cannot see it, so the robot stands and the user is told; the handler's intent
    (here the operator's) hands control back to APF."""
    rig.procs["human"].kill()
    rig.procs["human"].wait(timeout=10)
    t0 = time.monotonic()
    wait_for(lambda: any(o.selected == "stop" and o.braking for t, o in rig.outputs
                         if t >= t0), 10, "the robot to stand once the phone is gone")
    wait_for(lambda: "Phone camera lost." in rig.said, 10, "the voice to say the phone is lost")
    assert not any(o.selected == "apf" for t, o in rig.outputs if t >= t0)
    operator = Encoder("operator", key=KEY.encode())
    t1 = time.monotonic()
    for _ in range(3):
        rig.bus.publish("coego/intent", operator.encode(Intent(intent="forward")))
        time.sleep(0.2)
    wait_for(lambda: any(o.selected == "apf" for t, o in rig.outputs if t >= t1), 10,
             "control back to APF on the handler's intent")


def test_sigterm_on_the_dog_sends_stopmove_and_the_user_is_told(rig):
    dog = rig.procs["dog"]
    dog.send_signal(signal.SIGTERM)
    assert dog.wait(timeout=15) == 0
    calls = rig.sport_calls()
    assert calls[-1]["call"] == "StopMove", calls[-3:]
    # with the router gone the observer hears nobody: the voice node's own recording (its
    # session delivers its narration to its recorder) shows what it said
    wait_for(lambda: "Stop. The robot is not responding." in recorded_narration(
        rig.folder / "voice.mcap"), 15, "the voice node to announce the silent dog")


def recorded_narration(path: Path) -> list[str]:
    from coego_nav.sources.mcap import read_json_messages

    if not path.exists():
        return []
    return [msg["text"] for _, _, msg in read_json_messages(path, ["coego/narration"])]


def test_the_example_acl_lets_only_the_phone_brake(tmp_path):
    """scripts/zenoh-acl.json5 on the dog: an authenticated speaker cannot brake the robot,
    nor engage, release or steer it from any topic it may publish on, in any name; the phone
    can brake it, on its own command topic only."""
    import threading

    from coego_nav.sources.registry import make_source
    from coego_voice.daemon.config import load_daemon_config
    from coego_voice.daemon.nodes import DogNode, run
    from coego_voice.daemon.robots import DryRunRobot

    acl = Path(__file__).parents[1] / "scripts" / "zenoh-acl.json5"
    users = tmp_path / "users.txt"
    users.write_text("dog:d-pw\nhuman:h-pw\nvoice:v-pw\n")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    os.environ.update(COEGO_PW_DOG="d-pw", COEGO_PW_HUMAN="h-pw", COEGO_PW_VOICE="v-pw")
    cfg = load_daemon_config(daemon_toml(tmp_path), {"bus": {
        "type": "zenoh", "mode": "router", "listen": [endpoint], "user": "dog", "password_env": "COEGO_PW_DOG",
        "dictionary_file": str(users), "zenoh_config": str(acl)}})
    dog_bus = ZenohBus(cfg.bus)
    dog = DogNode(cfg, dog_bus, make_source(cfg.robot_camera, "robot"), DryRunRobot())

    def peer(user: str) -> ZenohBus:
        return ZenohBus(BusConfig(type="zenoh", connect=[endpoint], user=user,
                                  password_env=f"COEGO_PW_{user.upper()}",
                                  dictionary_file=str(users)))

    speaker, phone = peer("voice"), peer("human")

    def run_dog(seconds: float, brakes_from: ZenohBus | None = None) -> int:
        """Step the dog for `seconds` while `brakes_from` publishes brakes; the number of
        phone commands its arbiter accepted."""
        before = dog.arbiter.counters["accepted:phone"]
        stop = threading.Event()
        threading.Timer(seconds, stop.set).start()
        if brakes_from is not None:
            enc = Encoder("human")
            brake = Command(source="phone", vx=0.0, vy=0.0, wz=0.0, active=True, reason="b")

            def publish():
                while not stop.wait(0.03):
                    brakes_from.publish("coego/cmd/phone", enc.encode(brake))

            threading.Thread(target=publish, daemon=True).start()
        run([dog], 50.0, stop)
        return dog.arbiter.counters["accepted:phone"] - before

    def flood(bus: ZenohBus, topics: list[str], senders: list[str], seconds: float) -> None:
        """Every message type that could move the robot or the e-stop, under each sender
        name, on each topic, while the dog runs."""
        stop = threading.Event()
        threading.Timer(seconds, stop.set).start()
        msgs = [Command(source="phone", vx=0.0, vy=0.0, wz=0.0, active=True, reason="b"),
                Command(source="teleop", vx=0.6, vy=0.0, wz=0.0, active=True),
                Estop(engaged=True), Estop(engaged=False), Intent(intent="stop")]
        encoders = [Encoder(name) for name in senders]

        def publish():
            while not stop.wait(0.05):
                for topic in topics:
                    for enc in encoders:
                        for msg in msgs:
                            bus.publish(topic, enc.encode(msg))

        threading.Thread(target=publish, daemon=True).start()
        run([dog], 50.0, stop)

    try:
        run_dog(1.0)  # the robot camera and APF first
        assert run_dog(1.5, brakes_from=speaker) == 0
        assert dog.arbiter.selected == "apf"
        # from every topic the speaker may publish on (the ACL's telemetry), every message,
        # in every role's name: nothing moves the robot, the e-stop or its intent
        telemetry = ["coego/health/voice", "coego/narration", "coego/depth/x", "coego/color/x"]
        flood(speaker, telemetry, ["voice", "human", "operator", "dog"], 1.5)
        assert dog.arbiter.selected == "apf" and dog.pair.intent.intent == "forward"
        assert dog.arbiter.counters["accepted:phone"] == 0
        # the phone, on its own telemetry: neither
        flood(phone, ["coego/health/human", "coego/narration", "coego/hazard"],
              ["human", "operator"], 1.0)
        assert dog.arbiter.selected == "apf" and dog.pair.intent.intent == "forward"
        assert dog.decoder.rejected["wrong_topic"] > 50
        assert run_dog(1.5, brakes_from=phone) > 10
        assert dog.arbiter.selected == "phone"
    finally:
        dog.close()
        for bus in (speaker, phone, dog_bus):
            bus.close()


@pytest.mark.skipif(not shutil.which("openssl"), reason="needs openssl to make certificates")
def test_mutual_tls_refuses_a_session_without_a_certificate(tmp_path):
    """scripts/make-certs.sh + scripts/zenoh-tls.json5 (paths rewritten): a certified phone
    reaches the dog; a session without a client certificate does not."""
    scripts = Path(__file__).parents[1] / "scripts"
    certs = tmp_path / "tls"
    subprocess.run(["bash", str(scripts / "make-certs.sh"), str(certs), "localhost", "dog",
                    "human"], check=True, capture_output=True)
    example = (scripts / "zenoh-tls.json5").read_text().replace("/etc/coego/tls", str(certs))
    for node in ("dog", "human"):
        (tmp_path / f"{node}.json5").write_text(example.replace("dog", node))
    endpoint = f"tls/localhost:{free_port()}"
    dog = ZenohBus(BusConfig(type="zenoh", mode="router", listen=[endpoint],
                             zenoh_config=str(tmp_path / "dog.json5")))
    got = []
    dog.subscribe("coego/**", lambda topic, data: got.append(data))
    phone = ZenohBus(BusConfig(type="zenoh", connect=[endpoint],
                               zenoh_config=str(tmp_path / "human.json5")))
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(certs / "ca.pem")))
    intruder = zenoh.open(conf)
    try:
        wait_for(lambda: (phone.publish("coego/cmd/phone", b"certified"),
                          intruder.put("coego/cmd/phone", b"no certificate"),
                          b"certified" in got)[-1], 10, "the certified phone to get through")
        time.sleep(0.3)
        assert b"no certificate" not in got
    finally:
        intruder.close()
        phone.close()
        dog.close()
