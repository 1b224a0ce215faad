"""Replay speed of the field-test bags through the full graph, measured in one run.

    . scripts/env.sh && python bench/replay_speed.py [--repeat 3]

Prints, per bag, the recorded duration, the wall time of a deterministic
in-process replay and their ratio (how many times faster than real time).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from rcas_bringup.replay import replay_bag
from rcas_bringup.scenario import FIELD_RUNS

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    ns = parser.parse_args()
    print(f'| bag | messages | recorded [s] | replay wall [s] (median of {ns.repeat}) | x real time | wall / recorded |')
    print('|---|---|---|---|---|---|')
    for run in FIELD_RUNS:
        walls = []
        for _ in range(ns.repeat):
            stats, _ = replay_bag(ROOT / 'bags' / run.bag_name)
            walls.append(stats.wall_s)
        wall = statistics.median(walls)
        print(f'| {run.name} | {stats.messages_in} | {stats.bag_duration_s:.1f} | {wall:.2f} | '
              f'{stats.bag_duration_s / wall:.1f} | {wall / stats.bag_duration_s:.3f} |')


if __name__ == '__main__':
    main()
