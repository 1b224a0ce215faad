"""One conflict of an assessment, tick by tick: why was the warning late, or missing?

    python -m rcas_sim.explain --out out/assess                 # every missed conflict of a sweep
    python -m rcas_sim.explain --out out/assess --seed 7 --tram 10003 [--window-s 10]
    python -m rcas_sim.explain --out out/assess --seed 1 --tram 10709 --t 30.7 --alert   # any warning

The task is run again from its spec (``OUT/tasks/task_SEED.json``): the run without the
system for the conflict and its last moment, then the run with it up to the conflict,
watching the tram that ran into the other (and, at a merge, the other one too: either of
the two may be the one that should have stopped), as far as the sweep looks for the same
two trams colliding with the system (a minute). The ticks shown end at that collision, if
there is one (a warning elsewhere may have put it later), else at the run without's. Per
tick it prints the truth (speed,
acceleration, gap to the tram ahead, whether the driver attends to it), the estimate, the
age of the last CAM heard from the tram ahead, and the decision's terms. The numbers to
read: the decision's gap against the true one, and its margin at the last moment.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from rcas_sim.scoring import CONFLICT_WINDOW_S, collided_at, judged
from rcas_sim.chain import ChainConfig
from rcas_sim.world import Faults, Hazards, TaskSpec, WatchRow, run_task, stopping_of


@dataclass(frozen=True)
class Explanation:
    spec: TaskSpec
    tram: int
    other: int
    t: float                 # the collision in the run without the system
    kind: str
    last_moment_s: float
    warned_at_s: float       # the first WARNING of the tram within the window before (nan: none)
    collided: bool           # with the system
    rows: tuple[WatchRow, ...]
    judged_on: str = 'without'   # the run the last moment comes from (scoring.judged)
    other_rows: tuple[WatchRow, ...] = ()   # the other tram's ticks (a flank: both judge the merge)
    collided_at_s: float = math.nan         # the same two trams' collision with the system (nan: none)

    @property
    def lead_s(self) -> float:
        return self.last_moment_s - self.warned_at_s


def spec_of(task: dict) -> TaskSpec:
    """The TaskSpec a task file was run with."""
    s = dict(task['spec'])
    s['hazards'] = Hazards(**s['hazards'])
    s['faults'] = Faults(**s['faults'])
    s['refs'] = tuple(s.get('refs', ()))
    return TaskSpec(**s)


def explain(track_map, lines, spec: TaskSpec, tram: int, t: float | None = None,
            window_s: float = 10.0, config: ChainConfig | None = None) -> Explanation:
    """Run the task again and watch ``tram`` in its conflict (the first one it ran into at or
    after ``t - 1`` s; the first of the task when ``t`` is None). ``config``: the trams' chain
    (default the bundled tram.yaml's), as :func:`rcas_sim.scoring.run_pair` takes it."""
    config = config or ChainConfig.from_file()
    without = run_task(track_map, lines, spec, system=False, config=config)
    found = [c for c in without.conflicts if c['tram'] == tram and (t is None or c['t'] >= t - 1.0)]
    if not found:
        raise ValueError(f'tram {tram} ran into no tram in the task of seed {spec.seed}'
                         + (f' at or after {t - 1.0:.1f} s' if t is not None else ''))
    c = found[0]
    watch: dict[int, list[WatchRow]] = {tram: []}
    if c['kind'] == 'flank':
        watch[c['other']] = []
    # as long as the sweep looks for the same two trams colliding with the system (a warning
    # elsewhere may have delayed them; it also covers where the tram ahead is when mine stands)
    with_system = run_task(track_map, lines, spec, given=without.applied, watch=watch, pairs=[c], config=config,
                           until_s=c['t'] + CONFLICT_WINDOW_S + 1.0)
    # as the sweep's conflicts.csv has it
    warned_at, collided, last, judged_on = judged(c, with_system, stopping_of(config))
    hit = collided_at(c, with_system)
    t_end = hit if math.isfinite(hit) else c['t']   # the ticks up to the collision with the system, if any

    def window(rows: list[WatchRow]) -> tuple[WatchRow, ...]:
        return tuple(r for r in rows if t_end - window_s <= r.t < t_end + 1.0 - 1e-6)

    return Explanation(spec, tram, c['other'], c['t'], c['kind'], last, warned_at, collided, window(watch[tram]),
                       judged_on, window(watch.get(c['other'], [])), hit)


def explain_alert(track_map, lines, spec: TaskSpec, tram: int, t: float, window_s: float = 10.0,
                  config: ChainConfig | None = None) -> tuple[WatchRow, ...]:
    """Run the task again with the system up to ``t`` + 1 s and return ``tram``'s ticks of the
    ``window_s`` before: what its decision saw when it warned at ``t`` (a nuisance WARNING of
    the sweep's alerts, say, where there is no conflict to explain)."""
    config = config or ChainConfig.from_file()
    without = run_task(track_map, lines, spec, system=False, config=config)
    watch: dict[int, list[WatchRow]] = {tram: []}
    run_task(track_map, lines, spec, given=without.applied, watch=watch, config=config, until_s=t + 1.0)
    return tuple(r for r in watch[tram] if t - window_s <= r.t < t + 1.0 - 1e-6)


def _f(x: float, digits: int = 1) -> str:
    return f'{x:.{digits}f}' if math.isfinite(x) else '—'


def _judged(r: WatchRow) -> str:
    """The tram the decision judged worst, whichever kind (a flank's merging tram too)."""
    if r.judged_other == 0:
        return '—'
    return (f'{r.judged_other}: {_f(r.judged_speed_mps)}, {_f(r.judged_accel_mps2)} '
            f'({_f(r.judged_cam_speed_mps)}, {_f(r.judged_cam_accel_mps2)}, {_f(r.judged_cam_age_s)} s)')


def _rows(rows: tuple[WatchRow, ...], keys: list[float], every_s: float) -> list[str]:
    """A watched tram's ticks as table lines: a row per ``every_s``, every tick within 1 s of keys."""
    lines = ['| t | v | a | gap | attends | est track | est v | est a | p | σ_s | CAM age | level | '
             'judged gap | margin | d_br | reaction | d_s+widen | status | ahead on | its est | its CAM on (off mine) | '
             'judged tram: v, a (its CAM v, a, age) |',
             '|' + '---|' * 22]
    for r in rows:
        near = any(abs(r.t - k) <= 1.0 + 1e-9 for k in keys)
        if not near and abs(r.t / every_s - round(r.t / every_s)) > 1e-6:
            continue
        lines.append(
            f'| {r.t:.1f} | {r.speed_mps:.2f} | {r.accel_mps2:+.2f} | {_f(r.gap_m)} | {"no" if r.distracted else "yes"} '
            f'| {r.est_track} | {_f(r.est_speed_mps, 2)} | {_f(r.est_accel_mps2, 2)} | {_f(r.branch_probability, 2)} '
            f'| {_f(r.position_std_m, 2)} | {_f(r.cam_age_s)} | {r.level}{"" if r.judged else " (degraded)"} '
            f'| {_f(r.judged_gap_m)} | {_f(r.margin_m)} | {_f(r.braking_m)} | {_f(r.reaction_m)} | {_f(r.safety_m)} '
            f'| {r.status} | {r.ahead_track} | {r.ahead_est_track} | {r.cam_track} ({_f(r.cam_offset_m)}) '
            f'| {_judged(r)} |')
    return lines


def table(e: Explanation, every_s: float = 0.5) -> str:
    """The explanation as text: a header and a row per ``every_s`` (every tick within 1 s of
    the last moment and of the first warning)."""
    head = (f'seed {e.spec.seed}: tram {e.tram} ran into {e.other} ({e.kind}) at {e.t:.1f} s without the system; '
            f'last moment {_f(e.last_moment_s)} s, warned {_f(e.warned_at_s)} s, lead {_f(e.lead_s)} s, '
            + (f'collided at {e.collided_at_s:.1f} s with it' if e.collided else 'no collision with it')
            + ('; the last moment is the run with the system\'s (the trams were elsewhere in it)'
               if e.judged_on == 'with' else ''))
    keys = [x for x in (e.last_moment_s, e.warned_at_s) if math.isfinite(x)]
    lines = [head, *_rows(e.rows, keys, every_s)]
    if e.other_rows:
        lines += ['', f'tram {e.other}, the other one at the merge, in the same ticks:',
                  *_rows(e.other_rows, keys, every_s)]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m rcas_sim.explain', description=__doc__.split('\n\n')[0])
    ap.add_argument('--out', type=Path, required=True, help='the assessment directory (tasks/, conflicts.csv)')
    ap.add_argument('--seed', type=int, help='the task (default: every missed conflict of conflicts.csv)')
    ap.add_argument('--tram', type=int, help='the tram that ran into the other (with --seed)')
    ap.add_argument('--t', type=float, help='about when (with --seed; default its first conflict)')
    ap.add_argument('--window-s', type=float, default=10.0)
    ap.add_argument('--alert', action='store_true',
                    help="the tram's warning at --t, not a conflict (a nuisance WARNING, say)")
    args = ap.parse_args(argv)
    if args.seed is not None and args.tram is None:
        ap.error('--seed needs --tram')
    if args.alert and (args.seed is None or args.t is None):
        ap.error('--alert needs --seed, --tram and --t')
    if args.seed is not None:
        wanted = [(args.seed, args.tram, args.t)]
    else:
        with (args.out / 'conflicts.csv').open() as f:
            wanted = [(int(r['seed']), int(r['tram']), float(r['t'])) for r in csv.DictReader(f)
                      if r['missed'] == 'True']
        if not wanted:
            print(f'no missed conflict in {args.out / "conflicts.csv"}')
            return 0
    from rcas_sim.scoring import _network

    track_map, lines = _network()
    for seed, tram, t in wanted:
        task = args.out / 'tasks' / f'task_{seed}.json'
        if not task.exists():
            print(f'{task}: no such task', file=sys.stderr)
            return 1
        if args.alert:
            rows = explain_alert(track_map, lines, spec_of(json.loads(task.read_text())), tram, t, args.window_s)
            print(f'seed {seed}: tram {tram} in the {args.window_s:.0f} s up to its alert at {t:.1f} s')
            print('\n'.join(_rows(rows, [t], 0.5)), end='\n\n', flush=True)
            continue
        e = explain(track_map, lines, spec_of(json.loads(task.read_text())), tram, t, args.window_s)
        print(table(e), end='\n\n', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
