"""Text to speech and audio sinks: real espeak-ng synthesis, WAV fallback, panning."""

import numpy as np
import pytest

from coego_voice.audio import Audio, NullSink, WavFileSink, pan, read_wav
from coego_voice.espeak import choose_espeak
from coego_voice.sinks import make_sink
from coego_voice.tts import FakeSynthesizer, Pyttsx3Synthesizer, TTSError

# the library pyttsx3 speaks with: the system's or the bundled wheel's (no binary needed)
_ESPEAK = choose_espeak()
needs_espeak = pytest.mark.skipif(_ESPEAK.kind == "none", reason=str(_ESPEAK))


@pytest.fixture(scope="module")
def tts():
    synth = Pyttsx3Synthesizer()
    yield synth
    synth.close()


@needs_espeak
def test_pyttsx3_synthesizes_every_utterance_non_empty(tts):
    # the known trap: an engine reused after runAndWait writing empty files
    durations = [tts.synthesize(text).duration_s
                 for text in ("Stop.", "Chair, one metre ahead, slightly left.", "Door ahead.")]
    assert all(d > 0.3 for d in durations)
    assert durations[1] > durations[0]
    with pytest.raises(TTSError):
        tts.synthesize("   ")


@needs_espeak
def test_pyttsx3_from_several_threads(tts):
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(3) as pool:
        results = list(pool.map(tts.synthesize, ["one", "two three", "four five six"]))
    assert all(a.samples.size > 0 and a.sample_rate == 22050 for a in results)


def test_pan_puts_left_hazards_in_the_left_ear():
    mono = Audio(np.full(100, 10000, np.int16), 22050)
    left, right = pan(mono, 60.0), pan(mono, -60.0)
    assert left.samples.shape == (100, 2)
    assert left.samples[0, 0] > 9000 and abs(left.samples[0, 1]) < 10
    assert right.samples[0, 1] > 9000 and abs(right.samples[0, 0]) < 10
    centre = pan(mono, 0.0).samples[0]
    assert centre[0] == centre[1]


def test_wav_sink_writes_readable_files(tmp_path):
    sink = WavFileSink(tmp_path / "out", clock=lambda: 0.0)
    audio = FakeSynthesizer().synthesize("two words")
    sink.play(audio, label="Chair, one metre ahead.")
    (path,) = sink.files
    assert path.name == "0001_chair_one_metre_ahead.wav"
    back = read_wav(path)
    assert back.sample_rate == 22050 and np.array_equal(back.samples, audio.samples)


def test_auto_sink_falls_back_to_wav_without_an_audio_device(tmp_path, monkeypatch, caplog):
    import coego_voice.audio as audio_mod
    from coego_voice import sounddevice_sink

    def no_device():
        raise audio_mod.AudioUnavailable("no audio output device: Error querying device -1")

    monkeypatch.setattr(sounddevice_sink.SoundDeviceSink, "__init__",
                        lambda self, **kw: no_device())
    sink = make_sink("auto", tmp_path)
    assert isinstance(sink, WavFileSink)
    assert "writing speech to WAV" in caplog.text
    with pytest.raises(audio_mod.AudioUnavailable):
        make_sink("sounddevice", tmp_path)
    assert isinstance(make_sink("null", tmp_path), NullSink)


def test_the_wav_sinks_timeline_is_what_a_listener_heard(tmp_path):
    """Cut speech stops (faded) where the next starts; an earcon is mixed over speech."""
    t = [0.0]
    sink = WavFileSink(tmp_path, clock=lambda: t[0])
    level = Audio(np.full(22050, 10000, np.int16), 22050)  # 1 s of a constant level
    sink.play(level, token=1, label="first")
    t[0] = 0.5
    sink.play(level, token=2, label="second")  # barges in
    t[0] = 1.0
    sink.overlay(Audio(np.full(2205, 5000, np.int16), 22050), label="[zone]")
    t[0] = 2.0
    events = sink.events()
    assert [(e.token, e.kind) for e in events] == [(1, "cut"), (2, "ended")]
    assert events[1].t == pytest.approx(1.5)
    sink.close()
    heard = read_wav(tmp_path / "timeline.wav").samples[:, 0].astype(int)
    assert len(heard) == pytest.approx(1.5 * 22050, abs=2)
    assert heard[5000] == 10000 and heard[int(0.52 * 22050)] == 10000  # the fade, then 2
    assert heard[int(0.51 * 22050)] > 10000  # first fading out under the second
    assert heard[int(1.02 * 22050)] == 15000  # the earcon over speech


@needs_espeak
def test_the_fake_synthesizers_lengths_are_espeaks(tts):
    """The study's listener hears speech as long as espeak-ng would say it."""
    from coego_voice.phrasing import urgent_cache_keys

    fake = FakeSynthesizer()
    texts = list(urgent_cache_keys().values())[:12] + ["Wooden chair, one metre ahead."]
    errors = [abs(fake.synthesize(t).duration_s - tts.synthesize(t).duration_s) for t in texts]
    assert np.mean(errors) < 0.25 and max(errors) < 0.6


@needs_espeak
def test_the_first_utterance_of_a_process_is_said_at_the_configured_rate():
    """espeak-ng applies the rate asynchronously: unsettled, about 1 fresh process in 8 said
    its first utterance at the driver's 200 words a minute. Ten fresh processes each say one
    sentence twice; the two must be as long."""
    import subprocess
    import sys

    code = ("from coego_voice.tts import Pyttsx3Synthesizer; t = Pyttsx3Synthesizer(); "
            "s = 'Waist-height obstacle on your left.'; "
            "print(t.synthesize(s).duration_s, t.synthesize(s).duration_s)")
    for _ in range(10):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=60, check=True).stdout.split()
        first, second = map(float, out)
        assert first == pytest.approx(second, rel=0.02)
