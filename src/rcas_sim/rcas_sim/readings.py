"""One tram's sensors in a simulation: a GNSS receiver whose error is correlated, a
tachograph, an IMU. One model for every scene (the daily suite's and the city's).

The receiver's error is a first-order Gauss-Markov process per axis (``std_m`` over
``tau_s``) plus ``white_m`` of white noise, at the antenna ``antenna_m`` behind the front;
the tachograph reads every fifth step (2 Hz at 10 Hz) with ``tacho_std_mps``; the IMU every
step with ``imu_std_mps2``. Faults are set on the object: an outage (no fix), a multipath
jump (an offset added to the fix), a wheel slip (+3 m/s on the tachograph).
"""

from __future__ import annotations

import math

import numpy as np

from rcas_common.track_map import TrackMap


class TramSensors:
    IMU_STD_MPS2 = 0.3     # the IMU's white noise: what its Imu message reports as covariance

    def __init__(self, rng: np.random.Generator, std_m: float = 2.0, tau_s: float = 30.0, white_m: float = 0.5,
                 tacho_std_mps: float = 0.2, imu_std_mps2: float = IMU_STD_MPS2, antenna_m: float = 2.0,
                 dt_s: float = 0.1) -> None:
        self.rng = rng
        self.std_m, self.white_m, self.antenna_m = std_m, white_m, antenna_m
        self.tacho_std_mps, self.imu_std_mps2 = tacho_std_mps, imu_std_mps2
        self.phi = math.exp(-dt_s / tau_s)
        self.bias = rng.normal(0.0, std_m, 2)
        self.outage_until = -math.inf
        self.multipath_until = -math.inf
        self.jump = np.zeros(2)
        self.slip_until = -math.inf

    def read(self, track_map: TrackMap, t: float, k: int, tid: str, s: float, direction: int,
             v: float, a: float) -> tuple[tuple[float, float] | None, float | None, float]:
        """Step k at t of a tram whose front is at (tid, s) driving ``direction`` at v, a:
        ((lat, lon) of the fix or None, the tachograph's speed or None, the IMU's acceleration)."""
        self.bias = self.phi * self.bias + self.rng.normal(0.0, self.std_m * math.sqrt(1.0 - self.phi * self.phi), 2)
        fix = None
        if t >= self.outage_until:
            x, y, _ = track_map.xy_at(tid, s - direction * self.antenna_m)
            e = self.bias + self.rng.normal(0.0, self.white_m, 2)
            if t < self.multipath_until:
                e = e + self.jump
            fix = track_map.to_latlon(x + e[0], y + e[1])
        accel = a + self.rng.normal(0.0, self.imu_std_mps2)
        speed = None
        if k % 5 == 0:
            speed = 0.0 if v == 0.0 else max(v + self.rng.normal(0.0, self.tacho_std_mps), 0.0)
            if t < self.slip_until:
                speed += 3.0
        return fix, speed, accel
