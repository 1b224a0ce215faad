"""Time of one collision decision with N surrounding trams, measured in one run.

    . scripts/env.sh && python bench/collision_decision.py [--trams 50]

The trams stand and drive around the own tram on the Ostrava network when
../shared/data has it (else on the small test network): on its path, on
parallel and crossing tracks, and elsewhere within a few hundred metres.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np

from rcas_collision.decision import DecisionConfig, Other, Own, decide
from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import TrackMap, default_map_path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trams', type=int, default=50)
    parser.add_argument('--ticks', type=int, default=200)
    ns = parser.parse_args()
    path = ostrava_map_path() if ostrava_map_path().exists() else default_map_path('test_network.geojson')
    m = TrackMap.from_geojson_file(path)
    rng = np.random.default_rng(1)
    ids = sorted(m.tracks, key=lambda t: -m.tracks[t].length_m)
    me_track = ids[0]
    me = Own(100.0, me_track, m.tracks[me_track].length_m / 2, 12.0, 1, True)
    x0, y0, _ = m.xy_at(me.track_id, me.s_m)
    near = [p for p in m.nearby(x0, y0, 600.0)]
    others = []
    for k in range(ns.trams):
        proj = near[k % len(near)]
        t = m.tracks[proj.track_id]
        s = float(np.clip(proj.s_m + rng.uniform(-200, 200), 0.0, t.length_m))
        p = m.point_at(proj.track_id, s)
        others.append(Other(k + 2, 99.8, p.latitude_deg, p.longitude_deg,
                            (p.heading_deg + (0.0 if rng.random() < 0.5 else 180.0)) % 360.0,
                            float(rng.uniform(0.0, 15.0)), 30.0))
    cfg = DecisionConfig()
    brake_t = np.linspace(0.0, 5.5, 56)
    brake_s = 12.0 * brake_t - 0.5 * (12.0 / 5.5) * brake_t ** 2
    d = None
    for label, fresh in (('a new CAM from every tram at every tick (worst case)', True),
                         ('the same CAMs again (between CAMs)', False)):
        times = []
        for k in range(ns.ticks):
            # a new CAM moves its position: 1e-9 degree (0.1 mm) is enough to be new
            now = ([replace(o, latitude_deg=o.latitude_deg + 1e-9 * (k + 1)) for o in others]
                   if fresh else others)
            t0 = time.perf_counter()
            d = decide(me, float(brake_s[-1]), True, now, m, cfg, brake_t, brake_s)
            times.append(time.perf_counter() - t0)
        print(f'{label}: median {statistics.median(times) * 1e3:.2f} ms, '
              f'95 % {np.percentile(times, 95) * 1e3:.2f} ms over {ns.ticks} ticks')
    print(f'map {path.name}; {ns.trams} trams around the own tram; decision: level {d.level}, '
          f'type {d.collision_type}, other {d.other_station_id}')


if __name__ == '__main__':
    main()
