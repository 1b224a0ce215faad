"""One tram's live graph under a radio flood: state and decision rate, the real tram's CAMs.

    . scripts/env.sh && python bench/radio_flood.py [--seconds 12] [--modes none one channel]

Runs :func:`rcas_bringup.radio_flood.run` for each mode, measured in one run: no flood
(baseline), 10 000 signed CAMs/s from one station, and a full channel (300 stations x
10 Hz = 3 000 signed CAMs/s). The graph is the default one-process graph with the bridge
on the UDP radio (security strict); CPU is this whole process (all nodes and the probe)
over the flood, 100 % = one core. Goal (issue 12): states >= 9.5 Hz under both floods.
"""

from __future__ import annotations

import argparse

from rcas_bringup.radio_flood import MODES, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=12.0)
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES))
    a = parser.parse_args()
    print('| flood | frames/s sent | read by the bridge | dropped on arrival (rate) | queue / superseded | '
          'states [Hz] | decisions [Hz] | real tram CAMs (published / sent) | its delay p50 / p99 [ms] | '
          'graph CPU [% of a core] | /diagnostics |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for mode in a.modes:
        r = run(mode, seconds=a.seconds)
        name = {'none': 'none', 'one': '1 station', 'channel': '300 stations x 10 Hz'}[mode]
        print(f'| {name} | {r.sent / r.seconds:.0f} | {r.packets_read} | {r.rate_dropped} | '
              f'{r.queue_dropped} / {r.superseded} | {r.state_hz:.1f} | {r.decision_hz:.1f} | '
              f'{r.real_received} / {r.real_sent} | {1e3 * r.real_delay_p50_s:.0f} / {1e3 * r.real_delay_p99_s:.0f} | '
              f'{100 * r.cpu_share:.0f} | {"radio flood" if r.flood_reported else "-"} '
              f'(level {r.diagnostic_level}) |', flush=True)


if __name__ == '__main__':
    main()
