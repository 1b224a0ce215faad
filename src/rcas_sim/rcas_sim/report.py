"""The assessment's HTML report: one self-contained file (figures inlined as PNG, and
written beside it as ``figure_N_<title>.png``).

Its figures: the warning lead before the last moment a driver could still stop; the
rates with their 95 % intervals; the network coloured by the nuisance rate and the
degraded share at each junction. A script in the page counts the figures the browser
rendered (``data-figures-rendered`` on the body), which the headless test reads.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Any

import numpy as np

from rcas_sim.assess import Summary, table


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=110, bbox_inches='tight')
    return base64.b64encode(buf.getvalue()).decode()


def _figures(s: Summary) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from rcas_sim.scoring import _network
    from rcas_sim.lines import junctions

    out = []
    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    if s.leads_s:
        ax.hist(s.leads_s, bins=30, color='tab:blue')
    ax.axvline(0.0, color='tab:red', lw=1)
    ax.set_xlabel('warning lead before the last moment to brake [s]')
    ax.set_ylabel('conflicts')
    ax.set_title(f'{len(s.leads_s)} rear-end conflicts (left of the red line: too late)')
    out.append(('Warning lead', _png(fig)))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    rates = [('collisions with', s.collisions_with), ('collisions without', s.collisions_without),
             ('nuisance WARNING', s.warnings_nuisance), ('nuisance CAUTION', s.cautions_nuisance),
             ('every WARNING', s.warnings_all)]
    y = np.arange(len(rates))
    v = np.array([r.value for _, r in rates])
    lo = np.array([r.low for _, r in rates])
    hi = np.array([r.high for _, r in rates])
    ax.errorbar(v, y, xerr=[v - lo, hi - v], fmt='o', capsize=4)
    ax.set_yticks(y, [n for n, _ in rates])
    ax.set_xlabel('per tram-hour (95 % interval)')
    ax.set_xscale('symlog', linthresh=0.01)
    ax.set_xlim(0.0, max(float(np.nanmax(hi)), 0.01) * 2.0)   # rates are not negative; room for the top bar
    ax.set_title(f'{s.tram_hours:.0f} tram-hours')
    out.append(('Rates', _png(fig)))
    plt.close(fig)

    track_map, _ = _network()
    nodes = junctions(track_map)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, what in zip(axes, ('nuisance', 'degraded'), strict=True):
        for t in track_map.tracks.values():
            ax.plot(t.xy[:, 0], t.xy[:, 1], color='0.8', lw=0.6)
        xs, ys, cs = [], [], []
        for k, (x, yy) in enumerate(nodes):
            j = s.by_junction.get(k)
            if not j or j['decisions'] == 0:
                continue
            hours = j['decisions'] / 36000.0
            xs.append(x)
            ys.append(yy)
            cs.append(j['nuisance'] / hours if what == 'nuisance' else j['degraded'] / j['decisions'])
        sc = ax.scatter(xs, ys, c=cs, cmap='viridis_r' if what == 'nuisance' else 'magma_r', s=28)
        fig.colorbar(sc, ax=ax, shrink=0.7,
                     label='nuisance alerts per tram-hour near it' if what == 'nuisance' else 'degraded share')
        ax.set_aspect('equal')
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f'{what} at each junction (within 150 m)')
    out.append(('The network', _png(fig)))
    plt.close(fig)
    return out


def write_report(s: Summary, rows: list[dict[str, Any]], out: Path) -> Path:
    figures = _figures(s)
    body = [f'<h1>RCAS reliability assessment: Ostrava, {s.tram_hours:.0f} tram-hours</h1>',
            '<p>Map: OpenStreetMap contributors (2016 export), ODbL 1.0.</p>',
            '<pre>' + html.escape(table(s)) + '</pre>']
    for k, (title, data) in enumerate(figures, 1):
        # each figure also as a file of its own (for a README or a slide)
        (out / f'figure_{k}_{title.lower().replace(" ", "_")}.png').write_bytes(base64.b64decode(data))
        body.append(f'<h2>{html.escape(title)}</h2><img class="figure" alt="{html.escape(title)}" '
                    f'src="data:image/png;base64,{data}">')
    worst = sorted(((k, j) for k, j in s.by_junction.items() if k >= 0 and j['decisions']),
                   key=lambda kj: -kj[1]['nuisance'])[:10]
    body.append('<h2>Junctions with the most nuisance alerts</h2><table border="1"><tr><th>junction</th>'
                '<th>tram-hours near it</th><th>nuisance alerts</th><th>degraded</th></tr>')
    for k, j in worst:
        body.append(f'<tr><td>{k}</td><td>{j["decisions"] / 36000.0:.2f}</td><td>{j["nuisance"]}</td>'
                    f'<td>{j["degraded"] / j["decisions"]:.2%}</td></tr>')
    body.append('</table>')
    script = ('<script>window.addEventListener("load", function () {'
              'var n = Array.from(document.querySelectorAll("img.figure"))'
              '.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;'
              'document.body.setAttribute("data-figures-rendered", String(n)); });</script>')
    page = ('<!DOCTYPE html><html><head><meta charset="utf-8"><title>RCAS assessment</title></head><body>'
            + '\n'.join(body) + script + '</body></html>')
    path = out / 'report.html'
    path.write_text(page)
    return path
