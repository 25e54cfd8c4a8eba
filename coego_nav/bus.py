"""The message bus: topics carrying encoded `wire` messages between nodes.

`LocalBus` (one process, the default) delivers on the publisher's thread; `ZenohBus` rides on
Eclipse Zenoh across processes and devices as a star: the dog a router, every other node a
client of it. A router always forwards between its clients, where peers joined through it
depend on gossip linking them, which was seen to fail for a whole run. Endpoints from config,
multicast scouting off unless asked, user/password authentication and, through a Zenoh JSON5
file, TLS and access control. A subscriber's callback must be quick and must not raise: nodes
queue what they receive and handle it on their own loop thread.

Example:
    >>> bus = LocalBus()
    >>> got = []
    >>> bus.subscribe("coego/cmd/**", lambda topic, data: got.append((topic, data)))
    >>> bus.publish("coego/cmd/phone", b"x"); bus.publish("coego/narration", b"y")
    >>> got
    [('coego/cmd/phone', b'x')]
"""

from __future__ import annotations

import json
import logging
import os
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Literal

from msgspec import Meta

from coego_nav import wire
from coego_nav.config import ConfigError, Schema, require

log = logging.getLogger(__name__)

Callback = Callable[[str, bytes], None]


@dataclass(frozen=True)
class Binding:
    """What one topic carries: exactly one message type, from one role (the sender's name;
    None: any, for cameras), and for commands the source they speak for."""

    kind: type
    roles: frozenset[str] | None = None
    source: str = ""


class Topics:
    """Key expressions, under one prefix so that two robots on one network do not mix, and
    what each carries (`binding`): a message is only ever taken from its own topic, so a
    peer allowed to publish somewhere harmless (its health) cannot brake the robot there."""

    def __init__(self, prefix: str = "coego"):
        p = prefix.strip("/")
        self.all = f"{p}/**"
        self.estop = f"{p}/estop"
        self.coverage = f"{p}/coverage"
        self.formation = f"{p}/formation"
        self.hazard = f"{p}/hazard"
        self.zone = f"{p}/arbiter/zone"
        self.intent = f"{p}/intent"
        self.intent_state = f"{p}/intent/state"
        self.change = f"{p}/arbiter/change"
        self.output = f"{p}/arbiter/output"
        self.narration = f"{p}/narration"
        self._p = p
        dog, human, operator = frozenset({"dog"}), frozenset({"human"}), frozenset({"operator"})
        self._fixed = {
            self.estop: Binding(wire.Estop, operator),  # only the operator's releases it
            self.coverage: Binding(wire.Coverage, dog),
            self.formation: Binding(wire.Formation, dog),
            self.hazard: Binding(wire.HazardReport, human),
            self.zone: Binding(wire.Zone, dog),
            self.intent: Binding(wire.Intent, human | operator),
            self.intent_state: Binding(wire.IntentState, dog),
            self.change: Binding(wire.ArbiterChange, dog),
            self.output: Binding(wire.RobotOutput, dog),
            self.narration: Binding(wire.Narration, frozenset({"voice"})),
        }
        # a command's source is its topic's; who may speak for each is the ACL's to enforce
        # on the transport, and named here too (teleop: the operator)
        self._command_roles = {"apf": dog, "phone": human, "teleop": operator}

    def cmd(self, source: str = "*") -> str:
        return f"{self._p}/cmd/{source}"

    def health(self, node: str = "*") -> str:
        return f"{self._p}/health/{node}"

    def depth(self, camera: str) -> str:
        return f"{self._p}/depth/{camera}"

    def color(self, camera: str) -> str:
        return f"{self._p}/color/{camera}"

    def binding(self, topic: str) -> Binding | None:
        """What `topic` carries; None for a topic of no message of ours."""
        fixed = self._fixed.get(topic)
        if fixed is not None:
            return fixed
        head, _, name = topic.rpartition("/")
        if not name or "/" in name:
            return None
        if head == f"{self._p}/cmd":
            return Binding(wire.Command, self._command_roles.get(name), name)
        if head == f"{self._p}/health":
            return Binding(wire.Health, frozenset({name}))
        if head == f"{self._p}/depth":
            return Binding(wire.Depth)
        if head == f"{self._p}/color":
            return Binding(wire.Color)
        return None

    def vet(self, topic: str, msg) -> str | None:
        """None when `msg` belongs on `topic`; else the rejection counter's key:
        `wrong_topic` (not this topic's type, or no topic of ours) or `wrong_sender` (not
        from the role this topic is for, or a health report in another node's name)."""
        binding = self.binding(topic)
        if binding is None or type(msg) is not binding.kind:
            return "wrong_topic"
        if binding.roles is not None and msg.sender not in binding.roles:
            return "wrong_sender"
        if isinstance(msg, wire.Health) and f"{self._p}/health/{msg.node}" != topic:
            return "wrong_sender"
        if isinstance(msg, wire.Command) and msg.source != binding.source:
            return "wrong_source"  # the payload may not speak for another source
        return None


def matches(pattern: str, topic: str) -> bool:
    """Zenoh-style matching for the forms we use: exact, `a/*` (one chunk), `a/**` (any)."""
    p, t = pattern.split("/"), topic.split("/")
    for i, chunk in enumerate(p):
        if chunk == "**":
            return True
        if i >= len(t) or (chunk != "*" and chunk != t[i]):
            return False
    return len(p) == len(t)


class Bus(ABC):
    """Publish bytes on a topic; subscribe a callback to a pattern."""

    @abstractmethod
    def publish(self, topic: str, data: bytes) -> None: ...

    @abstractmethod
    def subscribe(self, pattern: str, callback: Callback) -> None: ...

    def close(self) -> None:
        """Release the transport."""

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalBus(Bus):
    """In-process delivery, synchronous, on the publisher's thread."""

    def __init__(self) -> None:
        self._subs: list[tuple[str, Callback]] = []
        self._lock = threading.Lock()

    def publish(self, topic: str, data: bytes) -> None:
        with self._lock:
            subs = [cb for pattern, cb in self._subs if matches(pattern, topic)]
        for callback in subs:
            try:
                callback(topic, data)
            except Exception:  # a subscriber's bug must not reach the publisher's loop
                log.exception("subscriber of %s failed", topic)

    def subscribe(self, pattern: str, callback: Callback) -> None:
        with self._lock:
            self._subs.append((pattern, callback))


Endpoint = Annotated[str, Meta(pattern=r"^[a-z0-9-]+/.+")]  # e.g. "tcp/127.0.0.1:7447"


@dataclass
class BusConfig(Schema):
    """`[bus]`: which transport, and for Zenoh how to reach and authenticate to the others."""

    SECTION = "bus"

    type: Literal["local", "zenoh"] = "local"
    prefix: Annotated[str, Meta(pattern=r"[^/]")] = "coego"
    mode: Literal["client", "router", "peer"] = "client"  # router: the hub (the dog)
    listen: list[Endpoint] = field(default_factory=list)  # e.g. ["tcp/0.0.0.0:7447"]
    connect: list[Endpoint] = field(default_factory=list)  # e.g. ["tcp/192.168.123.18:7447"]
    multicast_scouting: bool = False
    user: str = ""  # Zenoh usrpwd authentication: our user name ...
    password_env: str = "COEGO_BUS_PASSWORD"  # ... and the variable holding its password
    dictionary_file: str = ""  # user:password lines this node accepts from others
    zenoh_config: str = ""  # a Zenoh JSON5 file (TLS, access control), applied first
    key_file: str = ""  # shared secret: messages are HMAC-tagged and checked
    max_age_s: Annotated[float, Meta(gt=0, le=60)] = 0.5  # a message later than this is stale
    # how long a client waits at start-up for the node it connects to (the dog) to answer
    connect_timeout_s: Annotated[float, Meta(ge=0.01, le=3600)] = 30.0

    def rules(self) -> None:
        if self.type == "zenoh" and self.mode == "client":
            require(not self.listen, "bus.listen",
                    'a client does not listen: set [bus] mode = "router" on the node others '
                    'connect to (the dog), or remove listen')
            require(self.connect != [] or self.multicast_scouting, "bus.connect",
                    "a client needs the endpoint of the node it connects to (the dog): set "
                    "[bus] connect, or multicast_scouting = true")
        for name in ("dictionary_file", "zenoh_config", "key_file"):
            path = getattr(self, name)
            require(not path or Path(path).is_file(), f"bus.{name}", f"no such file: {path}")

    def as_client(self, connect_timeout_s: float) -> BusConfig:
        """The same bus for a one-shot tool (`coego status`, `coego intent`): a client of the
        node it connects to, which routes every node's messages to it in one hop, waiting
        `connect_timeout_s` for it (the tool's own bound, not a node's start-up wait). The
        dog's own config has no `connect`: its `listen` endpoints are reached on this host."""
        connect = self.connect or [local_endpoint(e) for e in self.listen]
        require(connect != [] or self.multicast_scouting, "bus.connect",
                "a client needs an endpoint to connect to: set [bus] connect (or listen, on "
                "the dog) or multicast_scouting = true")
        return replace(self, mode="client", listen=[], connect=connect,
                       connect_timeout_s=connect_timeout_s)

    def key(self) -> bytes | None:
        """The HMAC key, if one is configured (the file's bytes, stripped)."""
        if not self.key_file:
            return None
        key = Path(self.key_file).read_bytes().strip()
        require(len(key) >= 16, "bus.key_file", "the key must be at least 16 bytes")
        return key


_ANY_HOST = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}


def local_endpoint(endpoint: str) -> str:
    """A listen endpoint as this host reaches it: 'tcp/0.0.0.0:7447' -> 'tcp/127.0.0.1:7447'."""
    proto, _, address = endpoint.partition("/")
    host, sep, rest = address.rpartition(":")
    return f"{proto}/{_ANY_HOST.get(host, host)}{sep}{rest}" if sep else endpoint


def make_bus(cfg: BusConfig) -> Bus:
    """The configured transport; a missing Zenoh gives one line naming the extra."""
    return LocalBus() if cfg.type == "local" else ZenohBus(cfg)


class ZenohBus(Bus):
    """Eclipse Zenoh: one session; `publish` puts, `subscribe` declares a subscriber."""

    def __init__(self, cfg: BusConfig):
        try:
            import zenoh
        except ImportError:
            raise ConfigError("bus.type = 'zenoh' needs Eclipse Zenoh: "
                              "pip install 'coego[zenoh]'") from None
        self.cfg = cfg
        conf = zenoh_config(cfg)
        where = ", ".join(cfg.connect) or "a router found by multicast scouting"
        if cfg.mode == "client":
            log.info("bus: connecting to %s (waiting up to %g s)", where, cfg.connect_timeout_s)
        try:
            self.session = zenoh.open(conf)
        except Exception as exc:  # zenoh.ZError: a port in use, a bad certificate path, ...
            first = str(exc).split(" at ")[0]  # Rust's source location is noise to a user
            if cfg.mode == "client" and ("Unable to connect" in first
                                         or "timeout" in first.lower()):
                raise ConfigError(
                    f"bus: no answer from {where} within {cfg.connect_timeout_s:g} s: is the "
                    f"router there running and reachable (the dog's node, [bus] mode = "
                    f"\"router\")? Check [bus] connect, the credentials and zenoh_config") from None
            raise ConfigError(f"bus: cannot open the Zenoh session ({first}); check "
                              f"[bus] listen/connect and zenoh_config") from None
        self._publishers: dict[str, object] = {}
        self._subscribers: list[object] = []
        self._lock = threading.Lock()

    def publish(self, topic: str, data: bytes) -> None:
        with self._lock:
            pub = self._publishers.get(topic)
            if pub is None:
                pub = self._publishers[topic] = self.session.declare_publisher(topic)
        pub.put(data)

    def subscribe(self, pattern: str, callback: Callback) -> None:
        def on_sample(sample) -> None:
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception:
                log.exception("subscriber of %s failed", pattern)

        self._subscribers.append(self.session.declare_subscriber(pattern, on_sample))

    def close(self) -> None:
        try:
            self.session.close()
        except Exception as exc:  # closing twice, or a session already torn down
            log.debug("zenoh close: %s", exc)


def zenoh_config(cfg: BusConfig):
    """A `zenoh.Config` from ours: the JSON5 file first, then our keys on top."""
    import zenoh

    conf = zenoh.Config.from_file(cfg.zenoh_config) if cfg.zenoh_config else zenoh.Config()
    conf.insert_json5("mode", json.dumps(cfg.mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    if cfg.listen:
        conf.insert_json5("listen/endpoints", json.dumps(cfg.listen))
    if cfg.connect:
        conf.insert_json5("connect/endpoints", json.dumps(cfg.connect))
    if cfg.mode == "client":  # wait for the router rather than fail at once (Zenoh's default)
        wait_ms = json.dumps(max(10, round(cfg.connect_timeout_s * 1000)))
        conf.insert_json5("connect/timeout_ms", wait_ms)
        conf.insert_json5("scouting/timeout", wait_ms)  # the same wait for a scouted router
    auth: dict = {}
    if cfg.user:
        password = os.environ.get(cfg.password_env, "")
        require(password != "", "bus.user",
                f"user {cfg.user!r} is set but ${cfg.password_env} (its password) is empty")
        auth.update(user=cfg.user, password=password)
    if cfg.dictionary_file:
        auth["dictionary_file"] = cfg.dictionary_file
    if auth:
        conf.insert_json5("transport/auth/usrpwd", json.dumps(auth))
    return conf
