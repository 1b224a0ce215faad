"""The assessment end to end on a small sweep: Dask tasks, a resumed sweep, the merged
table, the CSV files and the report rendered by headless Chromium (OSM data from
../shared/data; skipped where it is absent, and the browser part where Chromium is)."""

from __future__ import annotations

import csv
import re
import shutil
import subprocess

import pytest

from rcas_common.paths import ostrava_map_path
from rcas_sim import assess

OSTRAVA = ostrava_map_path()
pytestmark = pytest.mark.skipif(not OSTRAVA.exists(), reason=f'the Ostrava OSM map is not at {OSTRAVA}')
CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')


def test_a_small_sweep_on_dask_resumes_and_reports(tmp_path):
    specs = assess.plan(0.3, task_s=50.0, warmup_s=20.0, headway_s=480.0, seed=11, refs=('1', '11'))
    assert [s.seed for s in specs] == [11, 12]
    rows = assess.run(specs, tmp_path, workers=2, quiet=True)
    assert [r['spec']['seed'] for r in rows] == [11, 12]
    files = sorted(p.name for p in (tmp_path / 'tasks').iterdir())
    assert files == ['task_11.json', 'task_12.json']
    # resumed: nothing is run again, the same numbers come back
    stamp = (tmp_path / 'tasks' / 'task_11.json').stat().st_mtime_ns
    again = assess.run(specs, tmp_path, workers=1, quiet=True)
    assert again == rows and (tmp_path / 'tasks' / 'task_11.json').stat().st_mtime_ns == stamp
    assert {r['code'] for r in rows} == {assess.code_digest()} and len(assess.code_digest()) == 12
    # a task done by other code (a sweep resumed after a change) is run again, the rest kept
    other = tmp_path / 'tasks' / 'task_12.json'
    other.write_text(other.read_text().replace(assess.code_digest(), 'a-change'))
    def results(rs: list[dict]) -> list[dict]:
        return [{k: v for k, v in r.items() if k not in ('cpu_s', 'wall_s')} for r in rs]
    assert results(assess.run(specs, tmp_path, workers=1, quiet=True)) == results(rows)
    assert (tmp_path / 'tasks' / 'task_11.json').stat().st_mtime_ns == stamp
    assert assess.code_digest() in other.read_text()
    s = assess.summarize(rows)
    assert s.tram_hours == pytest.approx(sum(r['tram_hours'] for r in rows))
    assert 0.2 < s.tram_hours < 0.6
    assert s.degraded.trials == sum(r['decisions'] for r in rows) > 1000
    assert s.warnings_all.count == sum(a['level'] == 'warning' for r in rows for a in r['alerts'])
    assessed = assess.table(s)
    assert 'missed warnings' in assessed and 'tram-hours per core-second' in assessed
    assert f'code {assess.code_digest()}' in assessed
    assess.write_csv(rows, tmp_path)
    with (tmp_path / 'tasks.csv').open() as f:
        assert [int(r['seed']) for r in csv.DictReader(f)] == [11, 12]
    from rcas_sim.report import write_report

    report = write_report(s, rows, tmp_path)
    assert report.stat().st_size > 20_000
    pngs = sorted(tmp_path.glob('figure_*.png'))
    assert [f.name for f in pngs] == ['figure_1_warning_lead.png', 'figure_2_rates.png', 'figure_3_the_network.png']
    assert all(f.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and f.stat().st_size > 5_000 for f in pngs)
    if CHROMIUM is None:
        pytest.skip('no Chromium here: the report was written, not rendered')
    dom = subprocess.run([CHROMIUM, '--headless', '--no-sandbox', '--disable-gpu', '--virtual-time-budget=10000',
                          '--dump-dom', report.as_uri()], capture_output=True, text=True, timeout=120).stdout
    assert re.search(r'data-figures-rendered="3"', dom), dom[-500:]


def test_the_lead_distribution_keeps_a_late_warning_judged_on_the_run_with_the_system():
    def conflict(lead: float, judged_on: str, outcome: str) -> dict:
        return dict(lead_s=lead, judged_on=judged_on, outcome=outcome, scenario='inattentive',
                    missed=outcome == 'late')
    row = dict(tram_hours=10.0, cpu_s=100.0, decisions=1000, degraded=10, collisions_with=0,
               collisions_without=4, hazards={'inattentive': 4}, junction_decisions={}, junction_degraded={},
               alerts=[], code='x',
               conflicts=[conflict(1.5, 'without', 'in time'), conflict(-0.4, 'with', 'late'),
                          conflict(0.0, 'with', 'in time'), conflict(float('nan'), 'without', 'diverged')])
    s = assess.summarize([row])
    # the late one is exact (its last moment found before the warning); the other judged on
    # the run with the system is only 'at least 0' and left out
    assert s.leads_s == [-0.4, 1.5]
    assert (s.conflicts, s.missed.count, s.diverged) == (3, 1, 1)
