"""The main job: replay the field-test bags through the full graph, print Table II, plot Fig. 6.

    rcas_fieldtests [--bags bags] [--out out/fieldtests]

For each bundled run it replays the bag through one tram's nodes
(deterministic, in-process), writes the output bag, prints the results beside
the paper's Table II and writes a PNG like the paper's Fig. 6.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcas_common.ros import to_sec
from rcas_bringup.bags import decode_by_topic, read_decoded
from rcas_bringup.replay import ReplayStats, replay_bag
from rcas_bringup.scenario import FIELD_RUNS, FieldRun, ScenarioConfig

# The field tests judge the braking prediction as the paper did: d_s = 0 (Table I) and the
# estimate taken as exact. The bundled tram.yaml deploys d_s = 1 m widened by 2 sigma.
PAPER_TABLE_I = {'collision': ['safety_margin_m:=0.0', 'uncertainty_sigmas:=0.0', 'on_sight_speed_mps:=0.0',
                               'on_sight_max_speed_mps:=0.0',
                               'normal_braking_mps2:=0.0']}

WARNING = 2


@dataclass(frozen=True)
class RunResult:
    """What one replayed field run shows."""

    run: FieldRun
    approach_kmh: float        # v_appr: the true speed when the warning condition became true
    warned: bool
    d_w_m: float               # estimated gap at the first warning
    true_gap_at_warning_m: float
    trigger_at_warning_m: float  # d_br + d_s + v t_r + lookahead at the first warning
    warning_lag_s: float       # first warning - warning condition true on the true state
    driver_reaction_s: float   # t_r_bar: braking onset - first warning
    final_gap_m: float         # d_g_bar: true gap at standstill
    earliest_warning_ratio: float  # true gap / (d_br + v t_r) at the first warning
    stats: ReplayStats


def analyse(run: FieldRun, outputs: dict[str, list[Any]], bag_topics: dict[str, list[Any]],
            stats: ReplayStats, namespace: str) -> RunResult:
    truth = bag_topics[f'{namespace}/truth/state']
    warnings = outputs.get(f'{namespace}/collision/warning', [])
    t_truth = [to_sec(g.header.stamp) for g in truth]
    first = next((w for w in warnings if w.level == WARNING), None)
    brake = next((g for g in truth if g.braking), None)
    condition = next(g for g in truth if g.warning_condition)
    approach_kmh = condition.speed_mps * 3.6
    nan = math.nan
    if first is None:
        return RunResult(run, approach_kmh, False, nan, nan, nan, nan, nan,
                         truth[-1].gap_m, nan, stats)
    tw = to_sec(first.header.stamp)
    i = min(range(len(t_truth)), key=lambda k: abs(t_truth[k] - tw))
    true_gap = truth[i].gap_m
    trigger = (first.braking_distance_m + first.safety_margin_m + first.reaction_distance_m
               + first.lookahead_distance_m)
    t_brake = to_sec(brake.header.stamp) if brake is not None else nan
    return RunResult(
        run=run, approach_kmh=approach_kmh, warned=True, d_w_m=first.gap_m,
        true_gap_at_warning_m=true_gap, trigger_at_warning_m=trigger,
        warning_lag_s=tw - to_sec(condition.header.stamp), driver_reaction_s=t_brake - tw,
        final_gap_m=truth[-1].gap_m, earliest_warning_ratio=true_gap / trigger, stats=stats)


def table(results: list[RunResult]) -> str:
    head = ('| v_appr [km/h] | d_w [m] (paper) | true gap at warning [m] | d_br+d_s+v*t_r+look [m] | '
            'warning lag [s] | t_r_bar [s] (paper) | d_g_bar [m] (paper) | replay speed |')
    rule = '|' + '---|' * 8
    rows = [head, rule]
    for r in results:
        rows.append(
            f'| {r.approach_kmh:.1f} | {r.d_w_m:.1f} ({r.run.paper_d_w_m:.1f}) | '
            f'{r.true_gap_at_warning_m:.1f} | {r.trigger_at_warning_m:.1f} | {r.warning_lag_s:+.2f} | '
            f'{r.driver_reaction_s:.1f} ({r.run.driver_reaction_s:.1f}) | '
            f'{r.final_gap_m:+.1f} ({r.run.paper_d_g_m:+.1f}) | {r.stats.speed_factor:.0f}x |')
    return '\n'.join(rows)


def plot(run: FieldRun, outputs: dict[str, list[Any]], bag_topics: dict[str, list[Any]],
         namespace: str, path: Path) -> None:
    """Fig. 6 of the paper: estimated d_g against d_br + v t_r, the warning marked, the true gap."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t0 = ScenarioConfig().start_unix_s
    warnings = [w for w in outputs.get(f'{namespace}/collision/warning', []) if w.judged
                and math.isfinite(w.gap_m)]
    truth = bag_topics[f'{namespace}/truth/state']
    tw = [to_sec(w.header.stamp) - t0 for w in warnings]
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    ax.plot(tw, [w.gap_m for w in warnings], label='estimated gap $d_g$')
    ax.plot(tw, [w.braking_distance_m + w.safety_margin_m + w.reaction_distance_m for w in warnings],
            label='$d_{br} + d_s + v_k t_r$')
    ax.plot([to_sec(g.header.stamp) - t0 for g in truth], [g.gap_m for g in truth], '--',
            color='0.4', label='true gap')
    first = next((w for w in warnings if w.level == WARNING), None)
    if first is not None:
        t = to_sec(first.header.stamp) - t0
        ax.plot([t], [first.gap_m], 's', color='red', markersize=9,
                label=f'warning: $d_w$ = {first.gap_m:.1f} m')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('distance [m]')
    ax.set_ylim(-5, max(120.0, 2.5 * run.paper_d_w_m))
    ax.set_title(f'{run.name}: approach {run.approach_kmh} km/h, driver reaction {run.driver_reaction_s} s')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right')
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_all(bags: Path, out: Path, namespace: str = '/tram_1',
            runs: tuple[FieldRun, ...] = FIELD_RUNS, plots: bool = True) -> list[RunResult]:
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for run in runs:
        bag = bags / run.bag_name
        stats, recorded = replay_bag(bag, out / f'{run.name}_out', namespace, overrides=PAPER_TABLE_I)
        outputs = decode_by_topic(m for _, _, m in recorded)  # what was just written, not read back
        inputs = read_decoded(bag, [f'{namespace}/truth/state'])
        results.append(analyse(run, outputs, inputs, stats, namespace))
        if plots:
            plot(run, outputs, inputs, namespace, out / f'{run.name}.png')
    return results


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='Replay the field-test bags; print Table II.')
    parser.add_argument('--bags', type=Path, default=Path('bags'))
    parser.add_argument('--out', type=Path, default=Path('out/fieldtests'))
    ns = parser.parse_args(args)
    results = run_all(ns.bags, ns.out)
    print()
    print('Rear-end field tests replayed through the full graph (paper Table II in brackets):')
    print(table(results))
    print()
    for r in results:
        print(f'{r.run.name}: {r.stats.messages_in} messages, {r.stats.bag_duration_s:.1f} s '
              f'replayed in {r.stats.wall_s:.2f} s; plot {ns.out / (r.run.name + ".png")}')
    missed = [r.run.name for r in results if not r.warned]
    if missed:
        print(f'NO WARNING in: {", ".join(missed)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
