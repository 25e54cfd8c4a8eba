"""Text to speech and audio sinks: real espeak-ng synthesis, WAV fallback, panning."""

import shutil

import numpy as np
import pytest

from coego_voice.audio import Audio, NullSink, WavFileSink, make_sink, pan, read_wav
from coego_voice.tts import FakeSynthesizer, Pyttsx3Synthesizer, TTSError

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None and
                                  shutil.which("espeak") is None,
                                  reason="espeak-ng not installed (apt-get install espeak-ng)")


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
    sink = WavFileSink(tmp_path / "out")
    audio = FakeSynthesizer().synthesize("two words")
    sink.play(audio, label="Chair, one metre ahead.")
    (path,) = sink.files
    assert path.name == "0001_chair_one_metre_ahead.wav"
    back = read_wav(path)
    assert back.sample_rate == 22050 and np.array_equal(back.samples, audio.samples)


def test_auto_sink_falls_back_to_wav_without_an_audio_device(tmp_path, monkeypatch, caplog):
    import coego_voice.audio as audio_mod

    def no_device():
        raise audio_mod.AudioUnavailable("no audio output device: Error querying device -1")

    monkeypatch.setattr(audio_mod.SoundDeviceSink, "__init__", lambda self: no_device())
    sink = make_sink("auto", tmp_path)
    assert isinstance(sink, WavFileSink)
    assert "writing speech to WAV" in caplog.text
    with pytest.raises(audio_mod.AudioUnavailable):
        make_sink("sounddevice", tmp_path)
    assert isinstance(make_sink("null", tmp_path), NullSink)
