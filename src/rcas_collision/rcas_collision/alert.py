"""The driver alert: a high-pitch tone, as in the paper's field tests (samples, WAV, playing)."""

from __future__ import annotations

import glob
import math
import shutil
import subprocess
import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Tone:
    """Beeps of one frequency: `beeps` of `beep_s` separated by `gap_s`."""

    frequency_hz: float = 2800.0   # high pitch, well inside a cab speaker's band
    beep_s: float = 0.15
    gap_s: float = 0.08
    beeps: int = 3
    amplitude: float = 0.6
    sample_rate_hz: int = 16000

    @property
    def duration_s(self) -> float:
        return self.beeps * self.beep_s + (self.beeps - 1) * self.gap_s


WARNING_TONE = Tone()
DEGRADED_TONE = Tone(frequency_hz=700.0, beep_s=0.4, gap_s=0.4, beeps=2)  # low: "system cannot judge"


def samples(tone: Tone) -> np.ndarray:
    """int16 samples; each beep ramps in and out over 5 ms (no clicks)."""
    n_beep = int(round(tone.beep_s * tone.sample_rate_hz))
    n_gap = int(round(tone.gap_s * tone.sample_rate_hz))
    t = np.arange(n_beep) / tone.sample_rate_hz
    ramp = np.minimum(1.0, np.minimum(t, tone.beep_s - t) / 0.005)
    beep = tone.amplitude * ramp * np.sin(2.0 * math.pi * tone.frequency_hz * t)
    parts = []
    for k in range(tone.beeps):
        parts.append(beep)
        if k + 1 < tone.beeps:
            parts.append(np.zeros(n_gap))
    return np.round(np.concatenate(parts) * 32767).astype(np.int16)


def write_wav(tone: Tone, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with wave.open(str(path), 'wb') as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(tone.sample_rate_hz)
        w.writeframes(samples(tone).tobytes())
    return path


def has_audio_output() -> bool:
    return shutil.which('aplay') is not None and bool(glob.glob('/dev/snd/pcmC*D*p'))


def sound(tone: Tone, path: str | Path, audio: bool) -> Path:
    """Write the tone as a WAV file and, with a sound card, play it (without waiting)."""
    path = write_wav(tone, path)
    if audio:
        subprocess.Popen(['aplay', '-q', str(path)])
    return path


def dominant_frequency(data: np.ndarray, sample_rate_hz: int) -> float:
    """The strongest frequency of a signal (for checking what was written)."""
    spectrum = np.abs(np.fft.rfft(data.astype(float) * np.hanning(len(data))))
    return float(np.fft.rfftfreq(len(data), 1.0 / sample_rate_hz)[int(np.argmax(spectrum))])


# The DENM causes a tram driver display names (EN 302 637-3 / CDD causeCode, subCauseCode).
DENM_CAUSES = {
    (97, 0): 'collision risk', (97, 1): 'longitudinal collision risk', (97, 2): 'crossing collision risk',
    (97, 3): 'lateral collision risk', (97, 4): 'collision risk with a vulnerable road user',
    (3, 0): 'roadworks', (94, 0): 'stationary vehicle', (99, 0): 'dangerous situation',
    (95, 0): 'emergency vehicle approaching',
}


def denm_text(station_id: int, cause_code: int, sub_cause_code: int, cancelled: bool) -> str:
    """One display line for a received DENM event."""
    cause = (DENM_CAUSES.get((cause_code, sub_cause_code)) or DENM_CAUSES.get((cause_code, 0))
             or f'cause {cause_code}/{sub_cause_code}')
    return f'DENM from station {station_id}: {cause}' + (' -- cancelled' if cancelled else '')
