"""The tachograph's speed from CAN frames, decoded with a DBC file. No ROS.

The tachograph of a tram (or its vehicle control unit) puts the speed on the vehicle
bus; which frame and signal depend on the vehicle, so both come from a DBC file and a
signal name. The bundled ``config/tco1.dbc`` describes SAE J1939 / FMS TCO1 (CAN id
0x0CFE6CEE, "TachographVehicleSpeed", 1/256 km/h in bytes 7-8). J1939 reserves the top
values of a signal: 0xFExx is an error indicator, 0xFFxx "not available"; both are
rejected, as are frames of the wrong length, values outside the DBC range and times
going backwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cantools

UNIT_TO_MPS = {'km/h': 1 / 3.6, 'kph': 1 / 3.6, 'm/s': 1.0, 'mph': 0.44704}


class TachoError(ValueError):
    """A DBC or signal that cannot give a speed (raised at start-up)."""


@dataclass(frozen=True)
class SpeedReading:
    t_s: float            # the frame's receive time (the CAN interface's clock)
    speed_mps: float


@dataclass
class TachoDecoder:
    """Frames in, speed readings out; rejections counted by reason in ``rejected``."""

    dbc_file: Path
    signal_name: str = 'TachographVehicleSpeed'
    rejected: dict[str, int] = field(default_factory=dict)
    frames: int = 0
    last_t: float = -math.inf

    def __post_init__(self) -> None:
        try:
            db = cantools.database.load_file(str(self.dbc_file))
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:
            raise TachoError(f'cannot read DBC {self.dbc_file}: {exc}') from exc
        found = [(m, s) for m in db.messages for s in m.signals if s.name == self.signal_name]
        if len(found) != 1:
            names = sorted({s.name for m in db.messages for s in m.signals})
            raise TachoError(f'DBC {self.dbc_file}: signal {self.signal_name!r} found {len(found)} times; '
                             f'it has: {", ".join(names)}')
        self.message, self.signal = found[0]
        unit = (self.signal.unit or '').strip()
        if unit not in UNIT_TO_MPS:
            raise TachoError(f'signal {self.signal_name}: unit {unit!r} is not a speed ({sorted(UNIT_TO_MPS)})')
        self.to_mps = UNIT_TO_MPS[unit]
        # J1939 ranges of a parameter by its top byte: up to 0xFA valid, 0xFB-0xFD reserved,
        # 0xFE error indicator, 0xFF not available (signals shorter than a byte: no such codes)
        self.top_shift = self.signal.length - 8 if self.signal.length >= 8 else None

    @property
    def frame_id(self) -> int:
        return self.message.frame_id

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def decode(self, arbitration_id: int, data: bytes, t_s: float) -> SpeedReading | None:
        """One frame; None for another frame or a rejected one (counted)."""
        if arbitration_id != self.message.frame_id:
            return None
        self.frames += 1
        if len(data) != self.message.length:
            self.reject('wrong length')
            return None
        raw = self.message.decode(bytes(data), decode_choices=False, scaling=False)[self.signal_name]
        if self.top_shift is not None and (top := raw >> self.top_shift) > 0xFA:
            self.reject({0xFF: 'not available', 0xFE: 'error indicator'}.get(top, 'reserved value'))
            return None
        value = raw * self.signal.scale + self.signal.offset
        lo, hi = self.signal.minimum, self.signal.maximum
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            self.reject('out of range')
            return None
        if not math.isfinite(t_s) or t_s <= self.last_t:
            self.reject('time went backwards' if t_s < self.last_t else 'duplicate time')
            return None
        self.last_t = t_s
        return SpeedReading(t_s, value * self.to_mps)
