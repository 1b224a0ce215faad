"""End-to-end latency of one tram's live graph: GNSS fix stamp -> collision decision, measured in one run.

    . scripts/env.sh && python bench/latency.py [--seconds 40] [--neighbours 0 50 100]

The one-process graph runs live on the wall clock with its bridge on the UDP radio
(security strict); a probe publishes 10 Hz GNSS fixes stamped with the time they are
sent (a tram standing on the depot track) and receives the decisions. Neighbours are
other stations' signed CAMs at 10 Hz each, 100-1000 m away, plus a real tram standing
60 m ahead (see rcas_bringup.radio_flood, mode 'channel'). Per fix: from its stamp to
the arrival of the first decision made on a state at least that new -- with the
event-driven estimate (publish_on_fix, the default) the state of that fix, with the
timer-driven one (publish_on_fix false, the paper's) the next 10 Hz tick's.
Printed: p50 / p99 / max [ms] per neighbour count and estimator mode, how many
stations' CAMs the bridge published (a check that the neighbours were heard), and the
graph's CPU (this process, 100 % = one core). Goal (issue 15): p99 <= 10 ms with 50 neighbours.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from rcas_bringup.radio_flood import run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=40.0,
                        help='flood window per run (40 s: about 375 fixes measured, so the p99 is not the maximum)')
    parser.add_argument('--neighbours', type=int, nargs='+', default=[0, 50, 100])
    a = parser.parse_args()
    print('| neighbours (10 Hz CAMs) | estimate | fixes | fix -> decision p50 / p99 / max [ms] | '
          'states [Hz] | stations heard | graph CPU [% of a core] |')
    print('|---|---|---|---|---|---|---|')
    for n in a.neighbours:
        for on_fix in (True, False):
            r = run('channel' if n else 'none', seconds=a.seconds, stations=max(n, 1),
                    estimator=(f'publish_on_fix:={str(on_fix).lower()}',))
            lat = np.array(r.fix_to_warning_s) * 1e3
            p50, p99, top = (np.percentile(lat, [50, 99, 100]) if lat.size else (math.nan,) * 3)
            print(f'| {n} | {"at each fix" if on_fix else "10 Hz timer"} | {lat.size} | '
                  f'{p50:.1f} / {p99:.1f} / {top:.1f} | {r.state_hz:.1f} | {len(r.stations_published)} | '
                  f'{100 * r.cpu_share:.0f} |', flush=True)


if __name__ == '__main__':
    main()
