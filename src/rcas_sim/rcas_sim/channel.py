"""The radio channel between trams: which CAMs arrive, judged from distance and line of sight.

The model (stated here, its sources named):

* **Path loss**: the urban (WINNER+ B1) model that 3GPP TR 36.885 (Annex A.1.4) and
  TR 37.885 (Table 6.2.1-1) prescribe for V2V at 5.9 GHz, with both antennas on the
  roof at ``ANTENNA_M``. Line of sight: 22.7 log10 d + 27.0 + 20 log10 fc below the
  breakpoint d'BP = 4 h' h' fc / c, 40 log10 d + 7.56 - 17.3 log10 h' - 17.3 log10 h'
  + 2.7 log10 fc beyond it (h' = h - 1 m, fc in GHz). Without it (a street corner):
  the Manhattan NLOS form, the distances along the two streets taken as the legs of a
  right angle over the straight line.
* **Shadowing**: log-normal, 3 dB with line of sight, 4 dB without (the same tables),
  drawn per CAM and receiver (no spatial correlation is modelled).
* **Line of sight**: buildings line the streets. It is assumed where the straight line
  between the two antennas stays within ``STREET_M`` of a track (the map's corridor
  raster, sampled every ``LOS_STEP_M``); elsewhere it is not.
* **Reception**: 23 dBm and 3 dBi antennas (TR 37.885), a noise floor of -174 dBm/Hz over
  10 MHz with a 9 dB noise figure; the packet error rate of a CAM at 6 Mbit/s (QPSK 1/2)
  is a logistic curve in the SNR, 50 % at ``SNR50_DB`` and ``SNR_SCALE_DB`` wide: an
  assumption of the shape of the IEEE 802.11p AWGN curves, not a measurement.
* **Delay**: a received CAM arrives ``DELAY_S`` after it was sent (one channel access and
  the bridge), the next decision tick.

No interference and no congestion control: a full channel is the flood bench's subject.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rcas_common.track_map import TrackMap

FC_GHZ = 5.9
ANTENNA_M = 3.5
TX_DBM = 23.0
ANTENNA_GAIN_DBI = 3.0
NOISE_DBM = -174.0 + 10.0 * math.log10(10e6) + 9.0
SNR50_DB = 5.0
SNR_SCALE_DB = 1.0
SHADOW_LOS_DB, SHADOW_NLOS_DB = 3.0, 4.0
STREET_M = 15.0
LOS_STEP_M = 10.0
MAX_RANGE_M = 1500.0     # beyond, no CAM arrives (the loss there is far beyond the budget)
DELAY_S = 0.1


def los_path_loss_db(d: np.ndarray) -> np.ndarray:
    h = ANTENNA_M - 1.0
    d_bp = 4.0 * h * h * FC_GHZ * 1e9 / 3e8
    d = np.maximum(d, 3.0)
    near = 22.7 * np.log10(d) + 27.0 + 20.0 * math.log10(FC_GHZ)
    far = 40.0 * np.log10(d) + 7.56 - 2 * 17.3 * math.log10(h) + 2.7 * math.log10(FC_GHZ)
    return np.where(d < d_bp, near, far)


def nlos_path_loss_db(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Manhattan NLOS over the two street legs d1, d2 (the smaller of the two orders)."""
    def one(dk: np.ndarray, dl: np.ndarray) -> np.ndarray:
        n = np.maximum(2.8 - 0.0024 * dk, 1.84)
        return los_path_loss_db(dk) + 17.9 - 12.5 * n + 10.0 * n * np.log10(np.maximum(dl, 3.0)) \
            + 3.0 * math.log10(FC_GHZ)
    return np.minimum(one(d1, d2), one(d2, d1))


def packet_error_rate(snr_db: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp((snr_db - SNR50_DB) / SNR_SCALE_DB))


@dataclass
class Channel:
    """Which receivers get a CAM: per sender, a draw for every tram in range."""

    track_map: TrackMap
    rng: np.random.Generator

    def __post_init__(self) -> None:
        self.corridor = self.track_map.corridor(STREET_M)

    def line_of_sight(self, lat0: float, lon0: float, lat: np.ndarray, lon: np.ndarray,
                      d: np.ndarray) -> np.ndarray:
        c = self.corridor
        n = np.maximum(np.ceil(d / LOS_STEP_M).astype(int), 1)
        k = int(n.max()) if len(n) else 1
        f = np.linspace(0.0, 1.0, k + 1)[None, :]
        la = lat0 + (lat[:, None] - lat0) * f
        lo = lon0 + (lon[:, None] - lon0) * f
        i = ((la - c.lat_min_deg) * c.cells_per_deg_lat).astype(int)
        j = ((lo - c.lon_min_deg) * c.cells_per_deg_lon).astype(int)
        inside = (i >= 0) & (i < c.rows) & (j >= 0) & (j < c.cols)
        idx = np.where(inside, i * c.cols + j, 0)
        cells = np.frombuffer(c.cells, dtype=np.uint8)
        bit = (cells[idx >> 3] >> (idx & 7)) & 1
        return np.all((bit == 1) & inside, axis=1)

    def delivered(self, x0: float, y0: float, lat0: float, lon0: float, xy: np.ndarray,
                  lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For one CAM sent at (x0, y0): which of the receivers at ``xy`` get it, their
        distance and whether they had line of sight."""
        dx, dy = xy[:, 0] - x0, xy[:, 1] - y0
        d = np.hypot(dx, dy)
        out = np.zeros(len(d), dtype=bool)
        near = d < MAX_RANGE_M
        if not near.any():
            return out, d, np.zeros(len(d), dtype=bool)
        los = np.zeros(len(d), dtype=bool)
        los[near] = self.line_of_sight(lat0, lon0, lat[near], lon[near], d[near])
        # the NLOS legs: the straight line's projections on the street axes are unknown here;
        # a right-angle corner over the straight line (d1 = d2 = d / sqrt 2) is the model's case
        leg = d / math.sqrt(2.0)
        pl = np.where(los, los_path_loss_db(d), nlos_path_loss_db(leg, leg))
        shadow = self.rng.normal(0.0, 1.0, len(d)) * np.where(los, SHADOW_LOS_DB, SHADOW_NLOS_DB)
        snr = TX_DBM + 2.0 * ANTENNA_GAIN_DBI - pl - shadow - NOISE_DBM
        out = near & (self.rng.random(len(d)) >= packet_error_rate(snr))
        return out, d, los
