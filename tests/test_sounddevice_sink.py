"""SoundDeviceSink, with the stream faked at the PortAudio boundary: the test pulls blocks."""

import doctest
import sys
import threading
import time
import types

import numpy as np
import pytest

import coego_voice.sounddevice_sink as sds
from coego_voice.audio import FADE_S, Audio, AudioUnavailable, PlaybackEvent
from coego_voice.sounddevice_sink import PacedStream, SoundDeviceSink

RATE = 22050
BLOCK = 256
BLOCK_S = BLOCK / RATE
FADE_N = int(round(FADE_S * RATE))  # 441


class FakeClock:
    """Time that moves only when a block is pulled."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class FakeStream:
    """PortAudio's stream as the sink sees it; the test pulls blocks synchronously."""

    def __init__(self, clock, samplerate, channels, blocksize, callback, **kwargs):
        self.clock = clock
        self.channels = channels
        self.blocksize = blocksize
        self.callback = callback
        self.kwargs = kwargs
        self.started = self.stopped = self.closed = 0
        self.blocks = 0

    def start(self):
        self.started += 1

    def stop(self):
        self.stopped += 1

    def close(self):
        self.closed += 1

    def pull(self, n_blocks=1, outdata=None):
        """Pull `n_blocks` blocks (the clock at each block's start), concatenated."""
        out = []
        for _ in range(n_blocks):
            self.clock.now = self.blocks * self.blocksize / RATE
            block = (np.full((self.blocksize, self.channels), np.nan, np.float32)
                     if outdata is None else outdata)  # NaN: what the sink leaves unwritten
            self.callback(block, self.blocksize, None, None)
            self.blocks += 1
            out.append(block.copy())
        return np.concatenate(out)


def make_sink(**kwargs):
    clock = FakeClock()
    streams = []

    def factory(**stream_kwargs):
        streams.append(FakeStream(clock, **stream_kwargs))
        return streams[0]

    sink = SoundDeviceSink(clock=clock, stream_factory=factory, **kwargs)
    return sink, streams[0]


def level(value, n, sample_rate=RATE, stereo=False):
    """A constant-level int16 signal, `value` of full scale (exact in float32)."""
    samples = np.full((n, 2) if stereo else n, int(value * 32768), np.int16)
    return Audio(samples, sample_rate)


def kinds(events):
    return [(e.token, e.kind) for e in events]


def test_an_utterance_plays_whole_then_reports_ended_once_mono_on_both_channels():
    sink, stream = make_sink()
    rng = np.random.default_rng(0)
    samples = rng.integers(-32768, 32767, 1000, endpoint=True).astype(np.int16)
    sink.play(Audio(samples, RATE), token=7, label="chair")
    assert stream.started == 1 and sink.busy
    out = stream.pull(5)
    expected = samples.astype(np.float32) / 32768.0
    assert np.array_equal(out[:1000, 0], expected) and np.array_equal(out[:1000, 1], expected)
    assert np.array_equal(out[1000:], np.zeros((5 * BLOCK - 1000, 2), np.float32))
    (event,) = sink.events()
    assert event == PlaybackEvent(7, "ended", 3 * BLOCK_S, 1000 / RATE)  # last sample: block 3
    stream.pull(3)
    assert sink.events() == [] and not sink.busy


def test_a_stereo_utterance_keeps_its_channels():
    sink, stream = make_sink()
    samples = np.stack([np.full(300, 8192), np.full(300, -16384)], axis=1).astype(np.int16)
    sink.play(Audio(samples, RATE), token=1)
    out = stream.pull(2)
    assert np.all(out[:300, 0] == 0.25) and np.all(out[:300, 1] == -0.5)
    assert kinds(sink.events()) == [(1, "ended")]


def test_the_stream_is_opened_once_with_a_callback_and_low_latency():
    sink, stream = make_sink()
    assert (stream.blocksize, stream.channels) == (BLOCK, 2)
    assert stream.kwargs["dtype"] == "float32" and stream.kwargs["latency"] == "low"
    assert stream.callback == sink._callback
    sink.close()
    sink.close()
    assert (stream.stopped, stream.closed) == (1, 1)


def test_a_second_play_cuts_the_first_fading_it_under_the_new_one_from_the_next_block():
    sink, stream = make_sink()
    sink.play(level(0.25, RATE), token=1)
    stream.pull(2)
    sink.play(level(0.5, RATE), token=2)
    out = stream.pull(4)[:, 0]
    ramp = np.linspace(1.0, 0.0, FADE_N, dtype=np.float32)
    assert out[0] == pytest.approx(0.75)  # the new one's first sample is in the very next block
    assert np.allclose(out[:FADE_N], 0.5 + 0.25 * ramp, atol=1e-6)
    assert np.all(out[FADE_N:] == 0.5)  # the old one is gone after FADE_S
    (cut,) = sink.events()
    assert (cut.token, cut.kind, cut.t) == (1, "cut", 2 * BLOCK_S)
    assert cut.played_s == pytest.approx((2 * BLOCK + FADE_N) / RATE)


def test_barge_in_reports_the_new_utterance_started_in_the_next_block_to_on_block():
    sink, stream = make_sink()
    seen = []
    sink.on_block = lambda tokens, t: seen.append((list(tokens), t))
    sink.play(level(0.25, RATE), token=1)
    stream.pull(2)
    sink.play(level(0.5, 100), token=2)
    stream.pull(1)
    assert seen == [([1], 0.0), ([], BLOCK_S), ([2], 2 * BLOCK_S)]


def test_overlay_mixes_over_speech_without_cutting_it():
    sink, stream = make_sink()
    sink.play(level(0.25, 4 * BLOCK), token=1)
    stream.pull(1)
    sink.overlay(level(0.125, 100), label="earcon")
    sink.overlay(level(0.0625, 50), label="earcon")  # cues sum with each other too
    out = stream.pull(1)[:, 0]
    assert np.all(out[:50] == 0.4375) and np.all(out[50:100] == 0.375)
    assert np.all(out[100:] == 0.25)
    assert sink.events() == []
    stream.pull(2)
    assert kinds(sink.events()) == [(1, "ended")]


def test_overlay_over_loud_speech_is_clipped_and_plays_over_silence_too():
    sink, stream = make_sink()
    sink.play(level(0.75, BLOCK), token=1)
    sink.overlay(level(0.5, 10))
    out = stream.pull(1)
    assert np.all(out[:10] == 1.0) and np.all(out[10:] == 0.75)
    sink.overlay(level(0.5, 10))
    out = stream.pull(1)
    assert np.all(out[:10] == 0.5) and np.all(out[10:] == 0.0)
    assert kinds(sink.events()) == [(1, "ended")]


def test_stop_fades_out_and_reports_cut_and_idle_output_is_exact_zeros():
    sink, stream = make_sink()
    assert np.array_equal(stream.pull(2), np.zeros((2 * BLOCK, 2), np.float32))
    sink.play(level(0.5, RATE), token=3)
    stream.pull(1)
    sink.stop()
    out = stream.pull(3)
    ramp = np.linspace(1.0, 0.0, FADE_N, dtype=np.float32)
    assert np.allclose(out[:FADE_N, 0], 0.5 * ramp, atol=1e-6)
    assert np.array_equal(out[FADE_N:], np.zeros((3 * BLOCK - FADE_N, 2), np.float32))
    (cut,) = sink.events()
    assert (cut.token, cut.kind) == (3, "cut")
    assert cut.played_s == pytest.approx((BLOCK + FADE_N) / RATE)
    sink.stop()  # nothing plays: nothing to report
    stream.pull(1)
    assert sink.events() == [] and not sink.busy


def test_bad_data_in_the_callback_does_not_raise_counts_an_error_and_is_silence():
    sink, stream = make_sink()
    sink.play(level(0.5, RATE), token=1)
    wrong = np.full((BLOCK, 1), np.nan, np.float32)  # a stream with one channel, not two
    out = stream.pull(1, outdata=wrong)
    assert sink.errors == 1 and np.array_equal(out, np.zeros((BLOCK, 1), np.float32))

    def broken_clock():
        raise RuntimeError("clock")

    sink.clock = broken_clock
    assert np.array_equal(stream.pull(1), np.zeros((BLOCK, 2), np.float32))
    assert sink.errors == 2
    sink.clock = stream.clock
    sink.on_block = lambda tokens, t: 1 / 0
    assert np.all(stream.pull(1) == 0.5)  # the hook's error is counted, the block still plays
    assert sink.errors == 3
    stream.callback(None, BLOCK, None, None)  # no buffer at all
    assert sink.errors == 4


def test_a_malformed_audio_counts_an_error_is_reported_cut_and_cuts_what_plays():
    sink, stream = make_sink()
    sink.play(level(0.5, RATE), token=1)
    stream.pull(1)
    for bad in (Audio(np.zeros((10, 3), np.int16), RATE), Audio(np.zeros(10, np.int16), 0),
                Audio(np.array(["a", "b"]), RATE), Audio(None, RATE)):
        sink.play(bad, token=2)
    sink.overlay(Audio(np.zeros((2, 2, 2), np.int16), RATE))
    assert sink.errors == 5
    stream.pull(3)
    assert kinds(sink.events()) == [(2, "cut")] * 4 + [(1, "cut")]
    assert np.array_equal(stream.pull(1), np.zeros((BLOCK, 2), np.float32))


def test_play_never_blocks_when_the_stream_never_pulls_and_every_token_is_reported_once():
    sink, stream = make_sink()
    audio = level(0.5, RATE)
    t0 = time.perf_counter()
    for token in range(100):
        sink.play(audio, token=token)
    elapsed = time.perf_counter() - t0
    assert elapsed < 1.0  # about 10 ms here; the bound only catches waiting on the device
    events = sink.events()
    assert [(e.token, e.kind, e.played_s) for e in events] == [(k, "cut", 0.0) for k in range(99)]
    assert sink.events() == [] and sink.busy
    out = stream.pull(1)  # the stream comes back: the last one plays from its start
    assert np.all(out == 0.5) and sink.events() == []
    sink.close()
    (cut,) = sink.events()
    assert (cut.token, cut.kind, cut.played_s) == (99, "cut", BLOCK / RATE)


def test_play_does_not_wait_for_a_callback_in_progress():
    sink, stream = make_sink()
    inside, release = threading.Event(), threading.Event()

    def slow_hook(tokens, t):  # a callback stuck in the middle of a block
        inside.set()
        release.wait(5.0)

    sink.on_block = slow_hook
    puller = threading.Thread(target=stream.pull, args=(1,))
    puller.start()
    assert inside.wait(5.0)
    t0 = time.perf_counter()
    sink.play(level(0.5, 100), token=1)
    sink.stop()
    sink.events()
    elapsed = time.perf_counter() - t0
    release.set()
    puller.join(5.0)
    assert elapsed < 1.0


def test_close_reports_what_was_waiting_as_cut_and_play_after_close_is_cut_at_once():
    sink, stream = make_sink()
    sink.play(level(0.5, RATE), token=1)
    sink.close()
    assert [(e.token, e.kind, e.played_s) for e in sink.events()] == [(1, "cut", 0.0)]
    sink.play(level(0.5, RATE), token=2)
    sink.overlay(level(0.5, 10))
    assert kinds(sink.events()) == [(2, "cut")]


def test_resampling_16k_mono_to_22050_keeps_the_duration_within_one_sample():
    sink, stream = make_sink()
    sink.play(level(0.5, 16000, sample_rate=16000), token=1)
    out = stream.pull(RATE // BLOCK + 2)
    assert abs(int(np.count_nonzero(out[:, 0] == 0.5)) - RATE) <= 1
    assert np.count_nonzero(out) == 2 * np.count_nonzero(out[:, 0])
    (ended,) = sink.events()
    assert ended.kind == "ended" and abs(ended.played_s - 1.0) <= 1 / RATE


def test_resampling_interpolates_linearly():
    ramp = Audio(np.arange(0, 16000, 10, dtype=np.int16), 16000)  # 1600 samples, 0.1 s
    y = sds.to_stream_samples(ramp, RATE, 1)[:, 0]
    assert len(y) == 2205
    t = np.arange(len(y)) * 16000 / RATE
    assert np.allclose(y, np.minimum(t, 1599) * 10 / 32768.0, atol=1e-6)


def test_paced_stream_calls_back_at_about_real_time():
    calls = []

    def callback(outdata, frames, time_info, status):
        assert outdata.shape == (BLOCK, 2) and frames == BLOCK
        calls.append(time.perf_counter())
        outdata[:] = 0.25

    stream = PacedStream(samplerate=RATE, channels=2, blocksize=BLOCK, callback=callback,
                         dtype="float32", latency="low")
    n = int(round(0.2 / BLOCK_S))  # 0.2 s of blocks
    t0 = time.perf_counter()
    stream.start()
    deadline = t0 + 5.0
    while len(calls) < n + 1 and time.perf_counter() < deadline:
        time.sleep(0.005)
    stream.stop()
    assert not stream.active and stream.error is None
    assert len(calls) > n and 0.1 < calls[n] - t0 < 2.0
    recorded = stream.recorded()
    assert len(recorded) == stream.blocks * BLOCK and np.all(recorded == 0.25)


def test_paced_stream_keeps_only_the_last_seconds():
    stream = PacedStream(RATE, 1, BLOCK, lambda out, *_: None, keep_s=0.05)
    for k in range(10):
        stream._keep(np.full((BLOCK, 1), k, np.float32))
    kept = stream.recorded()
    assert len(kept) == int(0.05 * RATE)
    assert kept[-1, 0] == 9 and np.all(np.diff(kept[:, 0]) >= 0)


def test_sink_on_a_paced_stream_plays_a_cue_into_recorded():
    sink = SoundDeviceSink(stream_factory=PacedStream)
    started = []
    sink.on_block = lambda tokens, t: started.extend((k, t) for k in tokens)
    submitted = time.monotonic()
    sink.play(level(0.5, int(0.05 * RATE)), token=5)
    events, deadline = [], time.monotonic() + 5.0
    while not events and time.monotonic() < deadline:
        time.sleep(0.01)
        events = sink.events()
    sink.close()
    assert kinds(events) == [(5, "ended")]
    assert len(started) == 1 and started[0][0] == 5 and started[0][1] >= submitted
    heard = sink.stream.recorded()
    assert abs(int(np.count_nonzero(heard[:, 0] == 0.5)) - int(0.05 * RATE)) == 0
    assert sink.errors == 0


def test_without_sounddevice_the_sink_is_unavailable(monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", None)  # import raises ImportError
    with pytest.raises(AudioUnavailable, match="sounddevice unavailable"):
        SoundDeviceSink()


def test_with_a_stream_factory_sounddevice_is_not_imported(monkeypatch):
    monkeypatch.setitem(sys.modules, "sounddevice", None)
    sink, stream = make_sink()
    sink.play(level(0.5, 10), token=1)
    assert np.all(stream.pull(1)[:10] == 0.5)


def fake_sounddevice(query_devices):
    opened = []

    class OutputStream:
        def __init__(self, **kwargs):
            opened.append(kwargs)
            self.latency = 0.01
            self.started = self.closed = False

        def start(self):
            self.started = True

        def stop(self):
            pass

        def close(self):
            self.closed = True

    return types.SimpleNamespace(query_devices=query_devices, OutputStream=OutputStream,
                                 opened=opened)


def test_no_output_device_makes_the_sink_unavailable(monkeypatch):
    def query_devices(kind=None):
        raise RuntimeError("Error querying device -1")

    monkeypatch.setitem(sys.modules, "sounddevice", fake_sounddevice(query_devices))
    with pytest.raises(AudioUnavailable, match="no audio output device: Error querying"):
        SoundDeviceSink()


def test_the_default_device_gets_one_low_latency_float32_stream_with_the_callback(monkeypatch):
    fake = fake_sounddevice(lambda kind=None: {"name": "speaker"})
    monkeypatch.setitem(sys.modules, "sounddevice", fake)
    sink = SoundDeviceSink()
    (kwargs,) = fake.opened
    assert kwargs == dict(samplerate=RATE, channels=2, dtype="float32", blocksize=BLOCK,
                          callback=sink._callback, latency="low")
    assert sink.stream.started
    sink.close()
    assert sink.stream.closed


def test_the_module_docstring_example_runs():
    result = doctest.testmod(sds, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def _real_output_device():
    try:
        import sounddevice as sd

        sd.query_devices(kind="output")
        return True
    except Exception:  # no library, no PortAudio, no device
        return False


@pytest.mark.skipif(not _real_output_device(), reason="no audio output device")
def test_the_real_default_device_plays_and_reports_ended():
    sink = SoundDeviceSink()
    try:
        sink.play(level(0.1, int(0.2 * RATE)), token=1)
        events, deadline = [], time.monotonic() + 5.0
        while not events and time.monotonic() < deadline:
            time.sleep(0.01)
            events = sink.events()
    finally:
        sink.close()
    assert kinds(events) == [(1, "ended")] and events[0].played_s == pytest.approx(0.2, abs=1e-3)
