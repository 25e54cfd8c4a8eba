"""The wire format and the bus: every rejection reason, counted, never raised."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from coego_nav.bus import BusConfig, LocalBus, Topics, matches
from coego_nav.config import ConfigError
from coego_nav.depth import DepthFrame
from coego_nav.geometry import Intrinsics
from coego_nav.messages import HumanHazard, Twist, VelocityCommand
from coego_nav.wire import (
    Command, Coverage, Decoder, Depth, Encoder, Formation, Narration, command_from_wire,
    command_to_wire, frame_from_wire, frame_to_wire,
)

KEY = b"0123456789abcdef-test-key"


def brake(**kw) -> Command:
    return Command(source="phone", vx=0.0, vy=0.0, wz=0.0, active=True, reason="head", **kw)


def test_round_trip_keeps_a_command_and_its_hazard():
    hazard = HumanHazard(1.0, 0.7, -12.0, 1.6, "head", math.inf, (0.7, -0.15, 1.6), 40)
    cmd = VelocityCommand(1.0, "phone", Twist(0.0, 0.2, -0.1), True, "evade", hazard)
    enc, dec = Encoder("phone"), Decoder()
    msg = dec.decode(enc.encode(command_to_wire(cmd)), received=5.0)
    back = command_from_wire(msg, received=5.0)
    assert back.twist == cmd.twist and back.active and back.reason == "evade"
    assert back.stamp == 5.0  # receipt time, not the sender's clock
    assert back.hazard.band == "head" and math.isinf(back.hazard.ttc_s)
    assert back.hazard.point_user == pytest.approx(hazard.point_user)


@pytest.mark.parametrize("bad, reason", [
    (dict(vx=float("nan")), "non_finite"),
    (dict(wz=float("inf")), "non_finite"),
    (dict(vx=12.0), "out_of_range"),
])
def test_bad_values_are_rejected_and_counted(bad, reason):
    fields = dict(source="phone", vx=0.0, vy=0.0, wz=0.0) | bad
    dec = Decoder()
    assert dec.decode(Encoder("phone").encode(Command(**fields)), received=0.0) is None
    assert dec.rejected == {reason: 1}


def test_wrong_version_type_and_garbage_are_rejected():
    dec, enc = Decoder(), Encoder("x")
    data = enc.encode(brake())
    raw = msgspec.msgpack.decode(data)
    raw[-5] = 99  # the version field
    assert dec.decode(msgspec.msgpack.encode(raw), 0.0) is None
    raw = msgspec.msgpack.decode(data)
    raw[0] = "teleport"  # unknown message type
    assert dec.decode(msgspec.msgpack.encode(raw), 0.0) is None
    assert dec.decode(b"\xc1\xff garbage", 0.0) is None
    assert dec.decode("not bytes", 0.0) is None
    assert dec.rejected == {"version": 1, "schema": 1, "malformed": 2}
    assert dec.decode(enc.encode(brake()), 0.0) is not None  # still working


def test_repeated_and_reordered_sequence_numbers_are_rejected():
    enc, dec = Encoder("phone"), Decoder()
    first, second = enc.encode(brake()), enc.encode(brake())
    assert dec.decode(second, 0.0) is not None
    assert dec.decode(first, 0.0) is None  # older than what was accepted
    assert dec.decode(second, 0.0) is None  # replayed
    assert dec.rejected["repeated"] == 2


def test_a_restarted_sender_is_accepted_again():
    dec = Decoder()
    for _ in range(3):
        assert dec.decode(Encoder("phone").encode(brake()), 0.0) is not None  # seq 1 each time
    assert not dec.rejected


def test_stale_is_judged_on_receipt_against_the_senders_clock_offset():
    t = [100.0]
    enc, dec = Encoder("phone", clock=lambda: t[0]), Decoder(max_age_s=0.5)
    assert dec.decode(enc.encode(brake()), received=7.0) is not None  # offset learnt: -93
    t[0] = 101.0
    assert dec.decode(enc.encode(brake()), received=8.1) is not None  # 0.1 s of latency
    t[0] = 102.0
    assert dec.decode(enc.encode(brake()), received=9.8) is None  # 0.8 s late
    assert dec.rejected == {"stale": 1}


def test_keyed_decoder_rejects_untagged_and_forged_messages():
    dec = Decoder(key=KEY)
    assert dec.decode(Encoder("phone", key=KEY).encode(brake()), 0.0) is not None
    assert dec.decode(Encoder("phone").encode(brake()), 0.0) is None
    assert dec.decode(Encoder("mallory", key=b"another-key-of-16-bytes").encode(brake()),
                      0.0) is None
    tampered = bytearray(Encoder("phone", key=KEY).encode(brake()))
    tampered[5] ^= 0x01
    assert dec.decode(bytes(tampered), 0.0) is None
    assert dec.rejected == {"bad_signature": 3}


def test_depth_round_trip_and_malformed_depth():
    k = Intrinsics(200.0, 200.0, 127.5, 95.5, 256, 192)
    data = np.random.default_rng(0).uniform(0.2, 4.0, (192, 256)).astype(np.float32)
    frame = DepthFrame.from_array(data, k, 0.0, frame_id="phone_depth", depth_scale=1.0)
    enc, dec = Encoder("phone"), Decoder()
    msg = dec.decode(enc.encode(frame_to_wire(frame, gravity=(0.0, 9.8, 0.0))), 1.0)
    back = frame_from_wire(msg, 1.0)
    assert np.array_equal(back.data, data) and back.intrinsics == k
    assert msg.gravity == (0.0, 9.8, 0.0)
    short = Depth(frame_id="x", encoding="z16", width=4, height=4, fx=1.0, fy=1.0, cx=1.0,
                  cy=1.0, data=b"\x00" * 10)
    assert dec.decode(enc.encode(short), 1.0) is None and dec.rejected == {"malformed": 1}


def test_other_checks():
    enc, dec = Encoder("v"), Decoder()
    assert dec.decode(enc.encode(Coverage(lost=True, pitch_deg=float("nan"))), 0.0) is None
    assert dec.decode(enc.encode(Narration(text="x" * 600, priority=1)), 0.0) is None
    assert dict(dec.rejected) == {"non_finite": 1, "out_of_range": 1}
    ok = dec.decode(Encoder("dog").encode(Formation(single_file=True, reason="held 3 s")), 0.0)
    assert ok.single_file is True and ok.reason == "held 3 s"
    assert dec.decode(enc.encode(Formation(single_file=False, reason="x" * 600)), 0.0) is None
    assert dec.rejected["out_of_range"] == 2


def test_topic_matching():
    t = Topics("coego")
    assert matches(t.cmd("*"), t.cmd("phone")) and not matches(t.cmd("*"), t.estop)
    assert matches(t.all, t.health("dog")) and matches(t.health("dog"), t.health("dog"))
    assert not matches("coego/cmd/phone", "coego/cmd/phone/x")


def test_local_bus_survives_a_failing_subscriber():
    bus, got = LocalBus(), []
    bus.subscribe("a/**", lambda topic, data: 1 / 0)
    bus.subscribe("a/**", lambda topic, data: got.append(data))
    bus.publish("a/b", b"1")
    assert got == [b"1"]


def test_bus_config_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match="bus.type"):
        BusConfig(type="mqtt")
    with pytest.raises(ConfigError, match="bus.connect"):
        BusConfig(connect=["127.0.0.1"])
    with pytest.raises(ConfigError, match="bus.key_file"):
        BusConfig(key_file=str(tmp_path / "absent"))
    short = tmp_path / "k"
    short.write_text("short")
    with pytest.raises(ConfigError, match="at least 16"):
        BusConfig(key_file=str(short)).key()


def test_bus_depth_source_pairs_colour_skips_bad_frames_and_times_out():
    import cv2

    from coego_nav.bus import Topics
    from coego_nav.sources import SourceError
    from coego_nav.sources.bus import BusDepthSource
    from coego_nav.wire import Color

    bus, topics, enc = LocalBus(), Topics(), Encoder("dog")
    cam = BusDepthSource(bus, topics, "robot", Decoder(), timeout_s=0.2)
    cam.connect()
    k = Intrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)
    frame = DepthFrame.from_array(np.full((48, 64), 1200, np.uint16), k, 0.0)
    bad = Depth(frame_id="robot_depth", encoding="z16", width=64, height=48, fx=1.0, fy=1.0,
                cx=1.0, cy=1.0, data=b"\x00" * 100)
    ok, jpg = cv2.imencode(".jpg", np.full((48, 64, 3), 200, np.uint8))
    bus.publish(topics.depth("robot"), enc.encode(bad))
    bus.publish(topics.color("robot"), enc.encode(Color(frame_id="c", format="jpeg",
                                                        data=jpg.tobytes())))
    bus.publish(topics.depth("robot"), enc.encode(frame_to_wire(frame)))
    got = cam.read()  # the malformed one was dropped by the decoder, the good one kept
    assert got.depth.data.shape == (48, 64) and got.color is not None
    assert cam.decoder.rejected == {"malformed": 1}
    with pytest.raises(SourceError, match="no depth"):
        cam.read()


def test_a_one_shot_tool_is_a_client_of_the_node_it_reaches():
    voice = BusConfig(type="zenoh", connect=["tcp/192.168.123.18:7447"], user="voice")
    assert voice.as_client(3.0) == BusConfig(type="zenoh", mode="client", connect_timeout_s=3.0,
                                             connect=["tcp/192.168.123.18:7447"], user="voice")
    dog = BusConfig(type="zenoh", mode="router", listen=["tls/0.0.0.0:7447", "tcp/[::]:7448",
                                                          "tcp/10.0.0.2:7449"])
    assert dog.as_client(3.0).connect == ["tls/127.0.0.1:7447", "tcp/[::1]:7448",
                                       "tcp/10.0.0.2:7449"]
    assert dog.as_client(3.0).listen == [] and dog.as_client(3.0).mode == "client"
    with pytest.raises(ConfigError, match="a client needs an endpoint"):
        BusConfig(type="zenoh", mode="peer").as_client(3.0)
    with pytest.raises(ConfigError, match="bus.mode: must be one of .client., .router., .peer."):
        BusConfig(mode="hub")


def test_a_node_is_a_client_by_default_and_a_client_neither_listens_nor_goes_nowhere():
    assert BusConfig(type="zenoh", connect=["tcp/10.0.0.2:7447"]).mode == "client"
    with pytest.raises(ConfigError, match='bus.listen: a client does not listen: set .bus. '
                                          'mode = "router"'):
        BusConfig(type="zenoh", listen=["tcp/0.0.0.0:7447"])
    with pytest.raises(ConfigError, match="bus.connect: a client needs the endpoint"):
        BusConfig(type="zenoh")
    assert BusConfig(type="zenoh", multicast_scouting=True).mode == "client"
    assert BusConfig().type == "local"  # the in-process bus: no endpoint needed


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_client_with_nobody_to_reach_says_so_once_its_wait_is_over():
    pytest.importorskip("zenoh")
    from coego_nav.bus import ZenohBus

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with pytest.raises(ConfigError, match=r"bus: no answer from tcp/127\.0\.0\.1:\d+ within "
                                          r"0\.3 s: is the router there running"):
        ZenohBus(BusConfig(type="zenoh", connect=[endpoint], connect_timeout_s=0.3))
    with pytest.raises(ConfigError, match=r"no answer from a router found by multicast scouting "
                                          r"within 0\.3 s"):
        ZenohBus(BusConfig(type="zenoh", multicast_scouting=True, connect_timeout_s=0.3))


def test_status_with_the_dog_down_says_so_within_its_wait(tmp_path):
    """`coego status --wait` bounds the connection too (a node's 30 s start-up wait is not
    the tool's): the one line comes after about --wait, not 30 s."""
    pytest.importorskip("zenoh")
    import time

    from coego_voice.daemon.app import _health_from_bus
    from coego_voice.daemon.config import load_daemon_config
    from daemon_world import daemon_toml

    bus = {"type": "zenoh", "mode": "router", "listen": [f"tcp/127.0.0.1:{_free_port()}"]}
    cfg = load_daemon_config(daemon_toml(tmp_path), {"bus": bus})
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match="within 1 s"):
        _health_from_bus(cfg, wait=1.0)
    assert time.monotonic() - t0 < 10  # a hang would be the 30 s


def test_a_client_started_before_the_dog_waits_for_it_and_then_hears_it():
    """The phone's nodes may come up first: the client's open waits for the router (up to
    connect_timeout_s) instead of failing, and a message then crosses."""
    pytest.importorskip("zenoh")
    import threading
    import time

    from coego_nav.bus import ZenohBus

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    routers: list = []
    starter = threading.Timer(1.0, lambda: routers.append(
        ZenohBus(BusConfig(type="zenoh", mode="router", listen=[endpoint]))))
    starter.start()
    t0 = time.monotonic()
    phone = ZenohBus(BusConfig(type="zenoh", connect=[endpoint], connect_timeout_s=20))
    waited = time.monotonic() - t0
    starter.join()
    try:
        assert waited >= 0.9 and routers  # it waited for the router, then opened
        got: list[bytes] = []
        routers[0].subscribe("coego/**", lambda topic, data: got.append(data))
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            phone.publish("coego/health/human", b"up")
            time.sleep(0.05)
        assert got and got[0] == b"up"
    finally:
        phone.close()
        for router in routers:
            router.close()


def test_zenoh_session_that_cannot_open_is_a_config_error():
    pytest.importorskip("zenoh")
    import socket

    from coego_nav.bus import ZenohBus

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ConfigError, match="cannot open the Zenoh session"):
            ZenohBus(BusConfig(type="zenoh", mode="router",
                                listen=[f"tcp/127.0.0.1:{port}"]))


def test_a_forged_stamp_seq_or_boot_does_not_mute_the_honest_messages_after_it():
    """One message stamped in the future, a sequence number near 2^63, a `boot` changed
    mid-stream: each is rejected and counted, and the sender's honest messages that follow
    still pass (they were muted, "stale" or "repeated", before)."""
    from coego_nav.wire import Decoder, Encoder, Estop

    t = [100.0]
    enc, dec = Encoder("operator", clock=lambda: t[0]), Decoder()

    def honest():
        t[0] += 0.02
        return dec.decode(enc.encode(Estop(engaged=False)), received=t[0] + 0.001)

    assert all(honest() for _ in range(5))
    forged = Encoder("operator", clock=lambda: t[0] + 50.0)  # 50 s in the future
    forged.boot, forged._seq["estop"] = enc.boot, 10
    assert dec.decode(forged.encode(Estop(engaged=True)), received=t[0]) is None
    assert all(honest() for _ in range(5)) and dec.rejected["future"] == 1
    forged._seq["estop"] = 2**63 - 2
    assert dec.decode(forged.encode(Estop(engaged=True)), received=t[0]) is None
    assert all(honest() for _ in range(5)) and dec.rejected["out_of_range"] == 1
    forged = Encoder("operator", clock=lambda: t[0])  # another boot, numbering on high
    forged._seq["estop"] = 5000
    assert dec.decode(forged.encode(Estop(engaged=True)), received=t[0]) is None
    assert all(honest() for _ in range(5)) and dec.rejected["bad_boot"] == 1
    restarted = Encoder("operator", clock=lambda: t[0])  # a real restart counts from 1
    assert dec.decode(restarted.encode(Estop(engaged=False)), received=t[0] + 0.001)


def test_with_a_key_a_replay_of_a_senders_earlier_run_is_refused():
    """Signed messages recorded before the sender restarted, replayed after: their boot is
    over, so they do not pass (the restart itself does)."""
    from coego_nav.wire import Decoder, Encoder, Estop

    key = b"0123456789abcdef0123456789abcdef"
    t = [0.0]
    dec = Decoder(key, clock=lambda: t[0])
    first = Encoder("operator", key, clock=lambda: t[0])
    recorded = [first.encode(Estop(engaged=False)) for _ in range(3)]
    assert all(dec.decode(m, received=t[0]) for m in recorded)
    second = Encoder("operator", key, clock=lambda: t[0])  # the operator's console restarted
    assert dec.decode(second.encode(Estop(engaged=True)), received=t[0])
    assert all(dec.decode(m, received=t[0]) is None for m in recorded)
    assert dec.rejected["bad_boot"] == 3
    assert dec.decode(second.encode(Estop(engaged=True)), received=t[0])
