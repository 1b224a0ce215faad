"""Fig. 3 of the paper, extended: braking distance over initial speed, dry and wet, +-4 % grade.

    braking_plot [--tram-type FILE] [--out out/braking_fig3.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rcas_braking.model import DRY, WET, TramType, predict_braking


def curves(tram: TramType, speeds_kmh: np.ndarray) -> dict[str, np.ndarray]:
    cases = {
        'model, dry, flat': (DRY, 0.0),
        'model, dry, +4 % (uphill)': (DRY, 0.04),
        'model, dry, -4 % (downhill)': (DRY, -0.04),
        'model, wet (c = d = 0.2), flat': (WET, 0.0),
    }
    out = {name: np.array([predict_braking(v / 3.6, tram, adh, grade, sample_dt=np.inf).stopping_distance_m
                           for v in speeds_kmh]) for name, (adh, grade) in cases.items()}
    out['0.5 v^2 / 2.2 m/s^2'] = 0.5 * (speeds_kmh / 3.6) ** 2 / 2.2
    return out


def main(args: list[str] | None = None) -> int:
    from rcas_braking.node import default_tram_type_file

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tram-type', type=Path, default=None)
    parser.add_argument('--out', type=Path, default=Path('out/braking_fig3.png'))
    ns = parser.parse_args(args)
    tram = TramType.from_yaml(ns.tram_type or default_tram_type_file())
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    speeds = np.linspace(0.0, 70.0, 71)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for name, d in curves(tram, speeds).items():
        ax.plot(speeds, d, '--' if name.startswith('0.5') else '-', label=name)
    ax.set_xlabel('initial speed [km/h]')
    ax.set_ylabel('braking distance [m]')
    ax.set_ylim(0, 120)
    ax.set_title(f'{tram.name}: braking distance (notch {tram.brake_notch}, from zero torque)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    ns.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(ns.out)
    print(f'wrote {ns.out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
