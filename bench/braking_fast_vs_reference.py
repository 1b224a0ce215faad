"""Fast braking predictor (closed form, quasi-static) against the full stiff model (Radau).

    . scripts/env.sh && python bench/braking_fast_vs_reference.py [--tram-type FILE]

Grid: 0-70 km/h (5 km/h) x grade -6 %...+6 % (1 %) x dry/wet x initial torque
0 / full traction. Prints the largest distance error against the tolerance
max(0.1 m, 0.5 %), the time per prediction of each (median over the grid) and
their ratio, all measured in this one run.
"""

from __future__ import annotations

import argparse
import statistics
import time

from rcas_braking.model import DRY, WET, BrakingError, TramType, full_traction_torque, predict_braking, simulate_reference
from rcas_braking.node import default_tram_type_file


def timed(f, repeat: int) -> tuple[object, float]:
    best = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best.append(time.perf_counter() - t0)
    return out, statistics.median(best)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tram-type', default=None)
    ns = parser.parse_args()
    tram = TramType.from_yaml(ns.tram_type or default_tram_type_file())
    fast_t, ref_t = [], []
    worst = (0.0, None)
    no_stop = agree_no_stop = 0
    for adh_name, adh in (('dry', DRY), ('wet', WET)):
        for g_pc in range(-6, 7):
            grade = g_pc / 100
            for kmh in range(5, 71, 5):
                v = kmh / 3.6
                for torque_name, torque0 in (('0', 0.0), ('full', full_traction_torque(v, tram))):
                    try:
                        fast, tf = timed(lambda: predict_braking(v, tram, adh, grade, torque0), 20)
                    except BrakingError:
                        fast, tf = None, None
                    try:
                        ref, tr = timed(lambda: simulate_reference(v, tram, adh, grade, torque0,
                                                                   max_time_s=300.0), 1)
                    except BrakingError:
                        ref, tr = None, None
                    if fast is None or ref is None:
                        no_stop += 1
                        agree_no_stop += (fast is None) and (ref is None)
                        continue
                    fast_t.append(tf)
                    ref_t.append(tr)
                    d_f, d_r = fast.stopping_distance_m, ref.stopping_distance_m
                    err = abs(d_f - d_r)
                    tol = max(0.1, 0.005 * d_r)
                    if err / tol > worst[0]:
                        worst = (err / tol, (adh_name, g_pc, kmh, torque_name, d_f, d_r, err, tol))
    n = len(fast_t)
    med_f, med_r = statistics.median(fast_t), statistics.median(ref_t)
    print(f'tram type {tram.name}; {n} grid points compared, {no_stop} without standstill '
          f'({agree_no_stop} of them agreed by both: wet rail, mu_max < down-grade)')
    adh_name, g_pc, kmh, torque_name, d_f, d_r, err, tol = worst[1]
    print('| quantity | fast (closed form) | reference (Radau) | ratio |')
    print('|---|---|---|---|')
    print(f'| median time per prediction | {med_f * 1e6:.1f} us | {med_r * 1e3:.1f} ms | {med_r / med_f:.0f}x |')
    print(f'| 95th percentile time | {sorted(fast_t)[int(0.95 * n)] * 1e6:.1f} us | '
          f'{sorted(ref_t)[int(0.95 * n)] * 1e3:.1f} ms | |')
    print(f'| largest |error| / tolerance | {worst[0]:.2f} | | |')
    print(f'worst point: {adh_name}, grade {g_pc:+d} %, {kmh} km/h, torque {torque_name}: '
          f'fast {d_f:.3f} m, reference {d_r:.3f} m, error {err:.3f} m, tolerance {tol:.3f} m')


if __name__ == '__main__':
    main()
