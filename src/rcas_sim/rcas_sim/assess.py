"""The reliability assessment: the city-scale Monte Carlo as tasks on Dask, one table, one report.

    ./rcas assess --tram-hours 1000 [--workers 2 | --scheduler tcp://HOST:8786] [--out out/assess]

Each task (:func:`rcas_sim.world.run_task`) is the whole city for ``--task-s`` seconds with
its own seed: run without the system (where would the hazards have led?) and with it
(every tram's chain judging, warned drivers braking). Tasks run on a Dask LocalCluster of
``--workers`` processes, or on the scheduler given; each finished task is written to
``OUT/tasks/task_SEED.json`` at once, and a task whose file is there, run by the same code
(:func:`code_digest`) for the same spec, is not run again (a sweep stopped half-way
resumes). The merged results are ``OUT/tasks.csv``,
``OUT/conflicts.csv`` and ``OUT/alerts.csv``; the report is ``OUT/report.html``.

Scored per conflict (a collision in the run without the system; :mod:`rcas_sim.scoring`):
was the tram that ran into the other warned before it, how long before the last moment its
driver could still have stopped (braking t_r = 1 s after the warning as the braking model
predicts, which is what eq. 3 assumes), and did it collide all the same. A WARNING or CAUTION is a nuisance when the tram is in no conflict
within the minute after it and no hazard struck it or the tram ahead in the minute before.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from rcas_sim.metrics import Rate, Share, binomial_share, poisson_rate
from rcas_sim.scoring import HAZARDS, _network
from rcas_sim.world import Faults, Hazards, TaskSpec

# -- planning and running ----------------------------------------------------------------

def trams_in_city(headway_s: float, refs: tuple[str, ...] = ()) -> int:
    from rcas_sim.city import Timetable, city_plans

    track_map, lines = _network()
    lines = [ln for ln in lines if not refs or ln.ref in refs]
    return len(city_plans(track_map, lines, Timetable(headway_s, 600.0), 0))


def plan(tram_hours: float, task_s: float, warmup_s: float, headway_s: float, seed: int,
         hazards: Hazards = Hazards(), faults: Faults = Faults(), refs: tuple[str, ...] = ()) -> list[TaskSpec]:
    """Enough tasks of task_s for the tram-hours asked (the last may overshoot), seeds in a row."""
    per_task = trams_in_city(headway_s, refs) * (task_s - warmup_s) / 3600.0
    n = max(int(math.ceil(tram_hours / per_task)), 1)
    return [TaskSpec(seed=seed + k, duration_s=task_s, warmup_s=warmup_s, headway_s=headway_s,
                     hazards=hazards, faults=faults, refs=refs) for k in range(n)]


def _bar(done: int, total: int, hours: float, started: float) -> str:
    width = 30
    filled = int(width * done / max(total, 1))
    rate = done / max(time.monotonic() - started, 1e-9)
    left = (total - done) / rate if rate > 0 else math.inf
    eta = f'{left / 60:.1f} min left' if math.isfinite(left) else ''
    return f'[{"#" * filled}{"." * (width - filled)}] {done}/{total} tasks, {hours:.1f} tram-h {eta}'


CODE_PACKAGES = ('rcas_common', 'rcas_estimator', 'rcas_braking', 'rcas_collision', 'rcas_v2x_bridge', 'rcas_sim')
PRESENTATION = ('assess.py', 'report.py', 'explain.py', 'metrics.py')   # the sweep, not its tasks


@lru_cache(maxsize=1)
def code_digest() -> str:
    """What a task's result depends on besides its spec: the source of the chain's and the
    simulation's packages (as imported, from src/ or install/ alike; not the sweep's own
    modules, so the table and report of a finished sweep can be made again by newer ones)
    and the tram's configuration. A sweep resumed later (another session) reuses a task only when this is
    the same, so that one table never mixes two versions of the code."""
    import hashlib
    import importlib

    h = hashlib.sha256()
    for name in CODE_PACKAGES:
        root = Path(importlib.import_module(name).__file__).parent
        for f in sorted(root.rglob('*.py')):
            if name == 'rcas_sim' and f.name in PRESENTATION:
                continue
            h.update(f'{name}/{f.relative_to(root)}'.encode())
            h.update(f.read_bytes())
    from rcas_sim.chain import ChainConfig

    h.update(repr(ChainConfig.from_file()).encode())
    return h.hexdigest()[:12]


def _reusable(path: Path, spec: TaskSpec) -> dict[str, Any] | None:
    """The task file's result when this code ran it for this spec, else None."""
    if not path.exists():
        return None
    try:
        done = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    same = done.get('code') == code_digest() and done.get('spec') == json.loads(json.dumps(asdict(spec)))
    return done if same else None


def run(specs: list[TaskSpec], out: Path, workers: int = 2, scheduler: str | None = None,
        quiet: bool = False) -> list[dict[str, Any]]:
    """Run the tasks not yet done (their files, by this code and of this spec), on Dask;
    every result, in seed order."""
    from distributed import Client, LocalCluster, as_completed

    tasks = out / 'tasks'
    tasks.mkdir(parents=True, exist_ok=True)
    done = {s.seed: tasks / f'task_{s.seed}.json' for s in specs}
    results = {s.seed: r for s in specs if (r := _reusable(done[s.seed], s)) is not None}
    todo = [s for s in specs if s.seed not in results]
    stale = sum(done[s.seed].exists() for s in todo)
    if not quiet:
        print(f'{len(specs)} tasks, {len(specs) - len(todo)} already done in {tasks} (code {code_digest()})'
              + (f'; {stale} done by other code or of another spec are run again' if stale else ''), flush=True)
    if todo:
        cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1,
                                                      processes=True, dashboard_address=None)
        with Client(scheduler or cluster) as client:
            # by its module's name (run as __main__, a function would be pickled by value and
            # a scheduler started by hand could not read it)
            from rcas_sim import scoring

            futures = client.map(scoring.run_pair, todo, pure=False)
            started, n, hours = time.monotonic(), len(specs) - len(todo), 0.0
            for fut in as_completed(futures):
                result = dict(fut.result(), code=code_digest())
                path = done[result['spec']['seed']]
                text = json.dumps(result)
                tmp = path.with_suffix('.tmp')
                tmp.write_text(text)
                tmp.replace(path)
                results[result['spec']['seed']] = json.loads(text)   # as a resumed sweep reads it
                n += 1
                hours += result['tram_hours']
                if not quiet:
                    print('\r' + _bar(n, len(specs), hours, started), end='', flush=True)
            if not quiet:
                print(flush=True)
        if cluster is not None:
            cluster.close()
    return [results[s.seed] for s in sorted(specs, key=lambda s: s.seed)]


# -- the merged table -------------------------------------------------------------------------

@dataclass
class Summary:
    tasks: int
    tram_hours: float
    cpu_s: float
    conflicts: int
    missed: Share
    collisions_with: Rate
    collisions_without: Rate
    warnings_nuisance: Rate
    cautions_nuisance: Rate
    warnings_all: Rate
    degraded: Share
    leads_s: list[float]
    by_scenario: dict[str, dict[str, Any]] = field(default_factory=dict)
    by_junction: dict[int, dict[str, Any]] = field(default_factory=dict)
    diverged: int = 0     # conflicts that did not arise with the system (not in ``conflicts``)
    codes: tuple[str, ...] = ()   # the code digests the tasks were run by (one, unless merged by hand)


def _lead_known(c: dict[str, Any]) -> bool:
    """Whether a conflict's lead is known: judged on the run with the system, the last moment
    is looked for only up to the warning, so a lead there is exact when late and only
    'at least 0' otherwise (left out of the distribution)."""
    lead = c['lead_s']
    if lead is None or not math.isfinite(lead):
        return False
    return c.get('judged_on', 'without') == 'without' or lead < 0.0


def summarize(rows: list[dict[str, Any]]) -> Summary:
    hours = sum(r['tram_hours'] for r in rows)
    conflicts = [c for r in rows for c in r['conflicts']]
    alerts = [a for r in rows for a in r['alerts']]
    leads = sorted(c['lead_s'] for c in conflicts if _lead_known(c))
    by_scenario: dict[str, dict[str, Any]] = {}
    diverged = sum(c['outcome'] == 'diverged' for c in conflicts)
    conflicts = [c for c in conflicts if c['outcome'] != 'diverged']
    for name in HAZARDS + ('traffic',):
        cs = [c for c in conflicts if c['scenario'] == name]
        ls = [c['lead_s'] for c in cs if _lead_known(c)]
        by_scenario[name] = dict(conflicts=len(cs), missed=binomial_share(sum(c['missed'] for c in cs), len(cs)),
                                 lead_median_s=float(np.median(ls)) if ls else math.nan,
                                 hazards=sum(r['hazards'].get(name, 0) for r in rows))
    by_junction: dict[int, dict[str, Any]] = {}
    for r in rows:
        for k, n in r['junction_decisions'].items():
            j = by_junction.setdefault(int(k), dict(decisions=0, degraded=0, nuisance=0))
            j['decisions'] += n
            j['degraded'] += r['junction_degraded'].get(k, 0)
    for a in alerts:
        if a['cause'] == 'nuisance':
            by_junction.setdefault(a['junction'], dict(decisions=0, degraded=0, nuisance=0))['nuisance'] += 1
    return Summary(
        len(rows), hours, sum(r['cpu_s'] for r in rows), len(conflicts),
        binomial_share(sum(c['missed'] for c in conflicts), len(conflicts)),
        poisson_rate(sum(r['collisions_with'] for r in rows), hours),
        poisson_rate(sum(r['collisions_without'] for r in rows), hours),
        poisson_rate(sum(a['cause'] == 'nuisance' and a['level'] == 'warning' for a in alerts), hours),
        poisson_rate(sum(a['cause'] == 'nuisance' and a['level'] == 'caution' for a in alerts), hours),
        poisson_rate(sum(a['level'] == 'warning' for a in alerts), hours),
        binomial_share(sum(r['degraded'] for r in rows), sum(r['decisions'] for r in rows)),
        leads, by_scenario, by_junction, diverged, tuple(sorted({r.get('code', '') for r in rows})))


def table(s: Summary) -> str:
    def ci(x: Rate | Share) -> str:
        return f'{x.value:.4g} [{x.low:.3g}, {x.high:.3g}]'

    q = np.percentile(s.leads_s, [5, 50, 95]) if s.leads_s else [math.nan] * 3
    lines = [
        f'{s.tasks} tasks, {s.tram_hours:.1f} tram-hours, {s.cpu_s:.0f} s of CPU '
        f'({s.tram_hours / max(s.cpu_s, 1e-9):.4f} tram-hours per core-second), code '
        + ', '.join(c or 'unrecorded' for c in s.codes),
        '| metric | value [95 % interval] |', '|---|---|',
        f'| conflicts (collisions without the system) | {s.conflicts}, and {s.diverged} that did not arise '
        'with it (neither warned nor collided, or warned of another tram) |',
        f'| missed warnings | {s.missed.count} of {s.missed.trials}: {ci(s.missed)}; one-sided 95 % upper bound '
        f'{s.missed.upper_one_sided:.3g} |',
        f'| warning lead before the last moment, 5 / 50 / 95 % [s] | {q[0]:.1f} / {q[1]:.1f} / {q[2]:.1f} |',
        f'| collisions per tram-hour, with the system | {ci(s.collisions_with)} ({s.collisions_with.count}) |',
        f'| collisions per tram-hour, without it | {ci(s.collisions_without)} ({s.collisions_without.count}) |',
        f'| nuisance WARNINGs per tram-hour | {ci(s.warnings_nuisance)} ({s.warnings_nuisance.count}) |',
        f'| nuisance CAUTIONs per tram-hour | {ci(s.cautions_nuisance)} ({s.cautions_nuisance.count}) |',
        f'| every WARNING per tram-hour | {ci(s.warnings_all)} ({s.warnings_all.count}) |',
        f'| degraded share of the decisions | {ci(s.degraded)} |',
        '', '| scenario | hazards injected | conflicts | missed [95 %] | lead median [s] |', '|---|---|---|---|---|']
    for name, d in s.by_scenario.items():
        m = d['missed']
        lines.append(f'| {name} | {d["hazards"]} | {d["conflicts"]} | {m.count} [{m.low:.2g}, {m.high:.2g}] | '
                     f'{d["lead_median_s"]:.1f} |')
    return '\n'.join(lines)


def write_csv(rows: list[dict[str, Any]], out: Path) -> None:
    def dump(name: str, records: list[dict[str, Any]]) -> None:
        with (out / name).open('w', newline='') as f:
            if not records:
                f.write('')
                return
            w = csv.DictWriter(f, fieldnames=list(records[0]))
            w.writeheader()
            w.writerows(records)
    dump('tasks.csv', [dict(seed=r['spec']['seed'], tram_hours=r['tram_hours'], decisions=r['decisions'],
                            degraded=r['degraded'], conflicts=len(r['conflicts']),
                            collisions_with=r['collisions_with'], collisions_without=r['collisions_without'],
                            warnings=sum(a['level'] == 'warning' for a in r['alerts']),
                            cautions=sum(a['level'] == 'caution' for a in r['alerts']),
                            cams_sent=r['cams_sent'], cams_heard=r['cams_heard'], cpu_s=r['cpu_s'])
                       for r in rows])
    dump('conflicts.csv', [c for r in rows for c in r['conflicts']])
    dump('alerts.csv', [a for r in rows for a in r['alerts']])


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tram-hours', type=float, default=20.0)
    parser.add_argument('--workers', type=int, default=2, help='LocalCluster worker processes')
    parser.add_argument('--scheduler', default=None, help='a running Dask scheduler (tcp://HOST:8786) instead')
    parser.add_argument('--out', type=Path, default=Path('out/assess'))
    parser.add_argument('--task-s', type=float, default=600.0, help='simulated seconds of the city per task')
    parser.add_argument('--warmup-s', type=float, default=60.0)
    parser.add_argument('--headway-s', type=float, default=480.0)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--lines', default='', help='only these lines (comma-separated refs; default: all)')
    ns = parser.parse_args(args)
    from rcas_common.paths import ostrava_map_path

    if not ostrava_map_path().exists():
        print(f'the Ostrava map is not at {ostrava_map_path()}', file=sys.stderr)
        return 1
    refs = tuple(r for r in ns.lines.split(',') if r)
    specs = plan(ns.tram_hours, ns.task_s, ns.warmup_s, ns.headway_s, ns.seed, refs=refs)
    t0 = time.monotonic()
    rows = run(specs, ns.out, ns.workers, ns.scheduler)
    wall = time.monotonic() - t0
    s = summarize(rows)
    write_csv(rows, ns.out)
    from rcas_sim.report import write_report

    report = write_report(s, rows, ns.out)
    print(table(s))
    print(f'wall time {wall:.0f} s for the tasks run now; CSV in {ns.out}; report {report}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
