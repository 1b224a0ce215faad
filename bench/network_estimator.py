"""Paper branch rule against multiple hypotheses on the real Ostrava network, measured in one run.

    . scripts/env.sh && python bench/network_estimator.py [--runs 200] [--length 3000]

Each run: a random stretch of DPO route 11 (seeded), GNSS sigma = 5 m, a 10 s
outage, two multipath jumps, a wheel-slip episode. Printed per rule: along-track
RMS outside the outage, wrong-branch rate (still on a wrong branch 30 m past a
switch's clearance point), distance past the clearance point until the right
branch is held (from the first fix where the clearance point was passed
in the outage; legs that never get 5 m apart are not scored), rejected measurements, time per estimator update (sensor
checks + filter + map projection, one 10 Hz tick).
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from rcas_bringup.network_eval import score_run
from rcas_bringup.network_scenario import NetworkRunSpec, ostrava_route, simulate_network_run


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=200)
    parser.add_argument('--length', type=float, default=3000.0)
    ns = parser.parse_args()
    loaded = ostrava_route()
    if loaded is None:
        return 1
    track_map, full = loaded
    rng = np.random.default_rng(2026)
    rules = ('paper', 'multi_hypothesis')
    acc = {r: {'sq': [], 'passages': 0, 'wrong': 0, 'resolve': [], 'slip': [], 'rejected': {}, 'us': [],
               'unobservable': 0, 'in_outage': 0} for r in rules}
    for k in range(ns.runs):
        spec = NetworkRunSpec(seed=1000 + k, d_from=float(rng.uniform(0, full.length_m - ns.length)),
                              length_m=ns.length)
        run = simulate_network_run(track_map, full, spec)
        for rule in rules:
            sc = score_run(track_map, run, rule)
            a = acc[rule]
            a['sq'].append(sc.rms_m ** 2)
            a['passages'] += sc.passages
            a['unobservable'] += sc.unobservable
            a['in_outage'] += sc.in_outage
            a['wrong'] += sc.wrong_branch
            a['resolve'] += sc.resolve_after_clearance_m
            a['slip'].append(sc.max_speed_err_in_slip_mps)
            for key, n in sc.rejected.items():
                a['rejected'][key] = a['rejected'].get(key, 0) + n
            a['us'] += sc.update_us
    print(f'{ns.runs} runs of {ns.length:.0f} m on DPO route 11 (Ostrava, OSM)')
    print('| | paper rule | multiple hypotheses |')
    print('|---|---|---|')

    def row(name, f):
        print(f'| {name} | ' + ' | '.join(f(acc[r]) for r in rules) + ' |')

    row('along-track RMS outside outages [m]', lambda a: f'{np.sqrt(np.mean(a["sq"])):.2f}')
    row('switch passages scored (of them in the outage)', lambda a: f'{a["passages"]} ({a["in_outage"]})')
    row('passages not scored: branches never 5 m apart', lambda a: f'{a["unobservable"]}')
    row('wrong-branch rate', lambda a: f'{a["wrong"] / max(a["passages"], 1):.1%} ({a["wrong"]})')
    def metres(x: float) -> str:
        return 'never' if not np.isfinite(x) else f'{x:.0f}'

    row('resolved past clearance, median / 95 % / max [m]',
        lambda a: ' / '.join(metres(float(q)) for q in (
            np.median(a['resolve']), np.percentile(a['resolve'], 95), np.max(a['resolve']))))
    row('max speed error in the wheel slip [m/s]', lambda a: f'{np.nanmax(a["slip"]):.2f}')
    for key in sorted(set(acc[rules[0]]['rejected']) | set(acc[rules[1]]['rejected'])):
        row(f'rejected {key}', lambda a, key=key: f'{a["rejected"].get(key, 0)}')
    row('time per update, median / 95 % [us]',
        lambda a: f'{statistics.median(a["us"]):.0f} / {np.percentile(a["us"], 95):.0f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
