"""TCO1 frames decoded with the bundled DBC: speeds, J1939 codes, bad frames."""

from __future__ import annotations

from pathlib import Path

import pytest

from rcas_drivers.can_tacho import TachoDecoder, TachoError

DBC = Path(__file__).resolve().parent.parent / 'config' / 'tco1.dbc'
TCO1 = 0x0CFE6CEE


def frame(raw_speed: int) -> bytes:
    return bytes([0x40, 0, 0, 0, 0, 0]) + raw_speed.to_bytes(2, 'little')


def test_speed_from_tco1():
    d = TachoDecoder(DBC)
    assert d.frame_id == TCO1
    r = d.decode(TCO1, bytes.fromhex('0000000000004055'), 1.0)   # 0x5540 / 256 = 85.25 km/h
    assert r.speed_mps == pytest.approx(85.25 / 3.6) and r.t_s == 1.0
    assert d.decode(TCO1, frame(0), 1.05).speed_mps == 0.0
    assert d.decode(TCO1, frame(0xFAFF), 1.10).speed_mps == pytest.approx(0xFAFF / 256 / 3.6)
    assert d.decode(0x18FEF100, frame(100), 1.15) is None and not d.rejected   # another frame


def test_bad_frames_are_rejected_by_reason():
    d = TachoDecoder(DBC)
    assert d.decode(TCO1, frame(0x1000), 2.0) is not None
    for data, t in ((frame(0xFFFF), 2.1), (frame(0xFE00), 2.2), (frame(0xFC00), 2.3),
                    (frame(0x1000)[:6], 2.4), (frame(0x1000), 1.9), (frame(0x1000), 2.0)):
        assert d.decode(TCO1, data, t) is None
    assert d.rejected == {'not available': 1, 'error indicator': 1, 'reserved value': 1, 'wrong length': 1,
                          'time went backwards': 1, 'duplicate time': 1}


def test_a_signal_the_dbc_does_not_have_is_refused_naming_what_it_has(tmp_path):
    with pytest.raises(TachoError, match="signal 'WheelSpeed' found 0 times; it has: DirectionIndicator, "
                                         'TachographVehicleSpeed, VehicleMotion'):
        TachoDecoder(DBC, 'WheelSpeed')
    with pytest.raises(TachoError, match='cannot read DBC'):
        TachoDecoder(tmp_path / 'none.dbc')
