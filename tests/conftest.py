"""Make the tests' helpers (scenes.py, tiny_models.py) importable."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import pytest  # noqa: E402

FAKES = Path(__file__).parent / "fakes"
FAKE_SDKS = ("pyrealsense2", "record3d", "unitree_sdk2py", "_log")


@pytest.fixture
def fake_sdks(monkeypatch):
    """The fake hardware SDKs (tests/fakes) under the real SDKs' names, fresh for each test;
    returns the fake call log module."""
    for name in list(sys.modules):
        if name.split(".")[0] in FAKE_SDKS:
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.syspath_prepend(str(FAKES))
    import _log

    _log.CALLS.clear()
    yield _log
    for name in list(sys.modules):
        if name.split(".")[0] in FAKE_SDKS:
            del sys.modules[name]


@pytest.fixture(scope="session")
def tiny_smolvlm(tmp_path_factory):
    """A tiny random SmolVLM (transformers files), built once per run."""
    pytest.importorskip("torch")
    pytest.importorskip("transformers")
    from tiny_models import build_tiny_smolvlm

    return build_tiny_smolvlm(tmp_path_factory.mktemp("tiny") / "tiny-smolvlm")
