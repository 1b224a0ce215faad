"""Is the estimators' position uncertainty in the city what their errors are? Measured in one run.

    . scripts/env.sh && python bench/city_calibration.py [--seed 7] [--seconds 60] [key=value ...]

Runs the city task (every line, the sweep's sensors and faults, with the system) and, for
every tram and tick after the warm-up whose estimate is valid and on its true track,
compares the estimate's error along the track with the standard deviation it reports
(sqrt of the published P[0, 0], which the decision widens eq. 3 by). Calibrated: z (error
over sigma) has an RMS of 1, 4.6 % beyond 2 and 0.3 % beyond 3. ``key=value`` set fields
of the estimators' NetworkConfig (``correlated_share=0.9 learn_correlation=False``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import yaml

from rcas_estimator.network import NetworkConfig
from rcas_sim.chain import ChainConfig
from rcas_sim.scoring import _network
from rcas_sim.world import TaskSpec, run_task


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--warmup-s', type=float, default=30.0)
    parser.add_argument('network', nargs='*', help='NetworkConfig fields, key=value')
    ns = parser.parse_args()
    # values are YAML, as the graph's -p overrides are
    fields = {k: yaml.safe_load(v) for k, v in (a.split('=', 1) for a in ns.network)}
    config = dataclasses.replace(ChainConfig.from_file(), network=NetworkConfig(**fields))
    track_map, lines = _network()
    rows: list[tuple[float, float, float]] = []

    def record(t: float, station: int, truth: tuple, est) -> None:
        tid, s, direction, v = truth
        if t >= ns.warmup_s and est is not None and est.valid and est.track_id == tid:
            rows.append(((est.s_m - s) * direction, est.position_std_m, est.speed_mps - v))

    run_task(track_map, lines, TaskSpec(seed=ns.seed, duration_s=ns.seconds, warmup_s=ns.warmup_s),
             config=config, on_estimate=record)
    e = np.array(rows)
    z = e[:, 0] / e[:, 1]
    print(f'city seed {ns.seed}, {ns.seconds:.0f} s, NetworkConfig {fields or "defaults"}: {len(e)} estimates')
    print('| along-track error RMS [m] | reported sigma, median [m] | z RMS | beyond 2 sigma | beyond 3 sigma | speed error RMS [m/s] |')
    print('|---|---|---|---|---|---|')
    print(f'| {math.sqrt(np.mean(e[:, 0] ** 2)):.2f} | {np.median(e[:, 1]):.2f} | {math.sqrt(np.mean(z * z)):.2f} | '
          f'{np.mean(abs(z) > 2):.1%} | {np.mean(abs(z) > 3):.1%} | {math.sqrt(np.mean(e[:, 2] ** 2)):.3f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
