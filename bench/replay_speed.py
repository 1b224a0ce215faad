"""Replay speed of the field-test bags through the full graph, measured in one run.

    . scripts/env.sh && python bench/replay_speed.py [--repeat 3]

Prints, per bag, the recorded duration, the wall time of a deterministic
in-process replay and their ratio (how many times faster than real time), with
/clock between messages at the default rate and only at message times.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from rcas_bringup.replay import CLOCK_HZ, replay_bag
from rcas_bringup.scenario import FIELD_RUNS

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    ns = parser.parse_args()
    print(f'| bag | clock between messages | messages | clock steps | recorded [s] '
          f'| replay wall [s] (median of {ns.repeat}) | x real time | wall / recorded |')
    print('|---|---|---|---|---|---|---|---|')
    for run in FIELD_RUNS:
        for hz in (CLOCK_HZ, 0.0):
            walls = []
            for _ in range(ns.repeat):
                stats, _ = replay_bag(ROOT / 'bags' / run.bag_name, clock_hz=hz)
                walls.append(stats.wall_s)
            wall = statistics.median(walls)
            print(f'| {run.name} | {f"{hz:g} Hz" if hz else "none"} | {stats.messages_in} | {stats.clock_ticks} '
                  f'| {stats.bag_duration_s:.1f} | {wall:.2f} | {stats.bag_duration_s / wall:.1f} '
                  f'| {wall / stats.bag_duration_s:.3f} |', flush=True)


if __name__ == '__main__':
    main()
