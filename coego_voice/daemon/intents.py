"""The handler's intents on the bus (`coego/intent`): from a keyboard on the phone node
(`coego node human --keys`), and from the operator (`coego intent forward|left|right|stop`).
The dog node turns them into where the APF pulls (`coego_nav.intent`).

Keys (one per line, then Enter, so any terminal works, a phone's SSH app included):
`f`/`w` forward, `l`/`a` left at the next opening, `r`/`d` right at the next opening,
`s` or a space stop.

Example:
    >>> [intent_for_key(k) for k in ("f", "A", " ", "x")]
    ['forward', 'left', 'stop', None]
"""

from __future__ import annotations

import argparse
import logging
import queue
import sys
import threading
import time
from pathlib import Path
from typing import IO

from coego_nav.bus import Bus, Topics, make_bus
from coego_nav.config import INTENTS, ConfigError
from coego_nav.wire import Encoder, Intent
from coego_voice.arguments import OneLineParser
from coego_voice.daemon.config import load_daemon_config

log = logging.getLogger(__name__)
KEYS = {"f": "forward", "w": "forward", "l": "left", "a": "left", "r": "right", "d": "right",
        "s": "stop", " ": "stop"}
REPEATS = 3  # the operator's intent is sent this many times: a fresh Zenoh session may miss
REPEAT_S = 0.2  # ... its first put before its routes are up (the dog ignores a repeated one)


def intent_for_key(line: str) -> str | None:
    """The intent a typed line asks for (its first character, or a whole intent's name);
    None for anything else."""
    text = line.strip().lower()
    if text in INTENTS:
        return text
    if not text and line.strip("\r\n") == " ":
        return "stop"
    return KEYS.get(text[:1]) if len(text) == 1 else None


class KeyboardIntents:
    """Reads `stream` (stdin) on its own thread; the node's loop `take`s what was typed, so
    the bus is only ever written from the loop's thread."""

    def __init__(self, stream: IO[str] | None = None):
        self.stream = stream if stream is not None else sys.stdin
        self._queue: queue.Queue[str] = queue.Queue(maxsize=32)
        self._thread = threading.Thread(target=self._run, name="keys", daemon=True)

    @property
    def started(self) -> bool:
        return self._thread.ident is not None

    def start(self) -> KeyboardIntents:
        self._thread.start()
        return self

    def _run(self) -> None:
        for line in self.stream:
            intent = intent_for_key(line)
            if intent is None:
                log.warning("key %r: type f (forward), l (left), r (right) or s (stop)",
                            line.strip())
                continue
            try:
                self._queue.put_nowait(intent)
            except queue.Full:  # nobody takes them: the loop is stuck, keep the newest
                log.warning("intent %s dropped: the node's loop is not taking them", intent)

    def take(self) -> list[str]:
        """The intents typed since the last call, oldest first."""
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out


def send_intent(bus: Bus, topics: Topics, encoder: Encoder, intent: str,
                repeats: int = REPEATS, pause_s: float = REPEAT_S) -> None:
    """Publish `intent` on the intent topic `repeats` times, `pause_s` apart."""
    if intent not in INTENTS:
        raise ConfigError(f"unknown intent {intent!r}; known: {', '.join(INTENTS)}")
    for k in range(repeats):
        bus.publish(topics.intent, encoder.encode(Intent(intent=intent)))
        if k + 1 < repeats:
            time.sleep(pause_s)


INTENT_CONNECT_S = 5.0  # an operator's command: said at once or refused, not left hanging


def main(argv=None) -> int:
    """`coego intent`: the operator tells the dog where to go."""
    parser = OneLineParser(
        prog="coego intent", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("intent", choices=INTENTS,
                        help="forward; left or right: turn at the next opening; stop: stand")
    parser.add_argument("--config", type=Path, help="daemon TOML with the [bus] to use "
                                                    "(user 'operator' under the ACL)")
    args = parser.parse_args(argv)
    try:
        cfg = load_daemon_config(args.config)
        if cfg.bus.type != "zenoh":
            print("coego intent: the config's bus is in-process ([bus] type = 'local'): nobody "
                  "else can hear it; use a config with [bus] type = 'zenoh'", file=sys.stderr)
            return 2
        bus = make_bus(cfg.bus.as_client(connect_timeout_s=INTENT_CONNECT_S))
    except ConfigError as exc:
        print(f"coego intent: {exc}", file=sys.stderr)
        return 2
    try:
        send_intent(bus, Topics(cfg.bus.prefix), Encoder("operator", cfg.bus.key()),
                    args.intent)
    finally:
        bus.close()
    print(f"intent {args.intent} sent")
    return 0
