"""The calls a fake SDK received: in memory, and as JSON lines in $COEGO_FAKE_SDK_LOG."""

import json
import os
import time

CALLS: list[tuple] = []


def note(sdk: str, call: str, *args) -> None:
    CALLS.append((sdk, call, *args))
    path = os.environ.get("COEGO_FAKE_SDK_LOG")
    if path:
        with open(path, "a") as f:
            f.write(json.dumps({"sdk": sdk, "call": call, "args": list(args),
                                "t": time.monotonic()}) + "\n")
            f.flush()
