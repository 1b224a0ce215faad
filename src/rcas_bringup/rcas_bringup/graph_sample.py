"""A sample of the city assessment judged again by the tram's node graph: the same decisions?

The assessment (:mod:`rcas_sim.world`) runs every tram's chain of cores. Here one task is run
with its trace on (every tram's readings, the CAM bytes it heard, its decisions), and a
sample of its trams is replayed through the tram's real node graph (estimator, braking,
collision and the bridge in one process on one executor, use_sim_time, the DDS radio), fed
as a bag replay is: per 100 ms tick the CAMs it heard, as the senders' bridges put them on
the air (GN + BTP-B + the same UPER bytes, signed with the test PKI), then its GNSS fix, IMU
sample and tachograph reading. Each tick's CollisionWarning of the graph is set beside the
chain's decision of that tick.

Open loop: the graph's warnings do not drive the tram (the chain's did, in the task), so the
two are compared on the same inputs throughout. A sampled tram whose chain crashed in the
task is left out (a node graph does not restart mid-replay here); the sample's task has no
crashes.

    ./rcas graph-sample [--seed 11] [--task-s 120] [--warmup-s 30] [--trams 4] [--lines 1,2] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from rcas_bringup import sensors
from rcas_bringup.closed_loop import DEPLOYED, graph_loop
from rcas_bringup.tram import MAP_NODES, merge_overrides
from rcas_collision.decision import LEVEL_CAUTION, LEVEL_WARNING
from rcas_common import ros
from rcas_common.track_map import TrackMap
from rcas_msgs.msg import RadioFrame
from rcas_sim.chain import EPOCH_UNIX_S
from rcas_sim.lines import Line
from rcas_sim.readings import TramSensors
from rcas_sim.world import FIX_COV, Faults, TaskSpec, TraceRow, run_task
from rcas_v2x_bridge import station
from rcas_v2x_bridge.cam_codec import decode_cam

FIX_STD_M = math.sqrt(FIX_COV[0])       # what the city's receivers report
IMU_STD_MPS2 = TramSensors.IMU_STD_MPS2   # what the city's IMUs have
CAM_LEAD_NS = 2_000_000   # a tick's CAMs reach the graph 2 ms before its sensor readings


@dataclass
class Comparison:
    """One tram's ticks: the chain's decisions against the graph's."""

    station_id: int
    ticks: int = 0
    same_level: int = 0
    same_judged: int = 0
    no_graph_decision: int = 0   # ticks at which the graph published nothing of that stamp
    chain_alerts: list[tuple[float, int]] = field(default_factory=list)   # (t, level) rising
    graph_alerts: list[tuple[float, int]] = field(default_factory=list)
    differ: list[tuple[float, int, int, str, str]] = field(default_factory=list)  # t, chain, graph, statuses
    cams: int = 0
    wall_s: float = 0.0


def _rising(alerts: list[tuple[float, int]], t: float, level: int, last: int) -> None:
    if (level == LEVEL_WARNING and last < LEVEL_WARNING) or (level == LEVEL_CAUTION and last < LEVEL_CAUTION):
        alerts.append((round(t, 1), level))


def on_air(data: bytes, t_unix: float) -> bytes:
    """A heard CAM's bytes as its sender's bridge transmits them: GN + BTP-B + those bytes,
    signed with the sender's test-PKI ticket."""
    fields = decode_cam(data)
    return station.cam_packet(fields, t_unix, sensors.signer(fields.station_id), uper=data)


def replay_tram(map_file: str, station_id: int, rows: list[TraceRow], alerts_dir: Path,
                namespace: str = '/tram_1', running_side: str = '') -> Comparison:
    """One tram's traced ticks through its node graph; the decisions compared tick by tick."""
    t_wall = time.perf_counter()
    tid, direction = rows[0].started or ('', 1)
    overrides = merge_overrides(DEPLOYED, {
        'estimator': [f'track_id:={tid}', f'driving_direction:={direction}', f'station_id:={station_id}']
        + ([f'running_side:={running_side}'] if running_side else []),
        'v2x_bridge': [f'station_id:={station_id}'],
        'driver_alert': [f'output_dir:={alerts_dir}']})
    for node in MAP_NODES:
        overrides.setdefault(node, []).append(f'map_file:={map_file}')
    out = Comparison(station_id)
    with graph_loop(namespace, None, overrides, False, station_id) as loop:
        last_chain = last_graph = 0
        for row in rows:
            t_unix = EPOCH_UNIX_S + row.t
            ns = int(round(t_unix * 1e9))
            msgs: list[tuple[str, int, Any]] = []
            for data in row.heard:
                packet = on_air(data, t_unix - 0.1)   # sent the tick before
                out.cams += 1
                msg = RadioFrame()
                msg.header.stamp = ros.to_stamp((ns - CAM_LEAD_NS) * 1e-9)
                msg.data = packet
                msgs.append((ros.RADIO_FRAME_TOPIC, ns - CAM_LEAD_NS, msg))
            if row.fix is not None:
                msgs.append((f'{namespace}/gnss/fix', ns, sensors.gnss_fix(t_unix, *row.fix, FIX_STD_M)))
            if row.accel_mps2 is not None:
                msgs.append((f'{namespace}/imu/data', ns, sensors.imu_accel(t_unix, row.accel_mps2, IMU_STD_MPS2)))
            if row.speed_mps is not None:
                msgs.append((f'{namespace}/tacho/twist', ns, sensors.tacho_speed(t_unix, row.speed_mps)))
            loop.deliver(msgs)
            w = loop.latest
            out.ticks += 1
            if w is None or abs(ros.to_sec(w.header.stamp) - t_unix) > 0.05:
                out.no_graph_decision += 1
                level, judged, status = (w.level, w.judged, w.status) if w is not None else (0, False, 'nothing yet')
            else:
                level, judged, status = w.level, w.judged, w.status
            out.same_level += level == row.level
            out.same_judged += judged == row.judged
            if level != row.level or judged != row.judged:
                out.differ.append((row.t, row.level, level, row.status, status))
            _rising(out.chain_alerts, row.t, row.level, last_chain)
            _rising(out.graph_alerts, row.t, level, last_graph)
            last_chain, last_graph = row.level, level
    out.wall_s = time.perf_counter() - t_wall
    return out


def choose(traces: dict[int, list[TraceRow]], n: int) -> list[int]:
    """The sample: the trams whose chains alerted most, then the busiest listeners, each with
    one unbroken run of its chain (no crash, no restart)."""
    whole = {sid: rows for sid, rows in traces.items()
             if rows and rows[0].started is not None and not any(r.started for r in rows[1:])}

    def alerts(rows: list[TraceRow]) -> int:
        return sum(1 for a, b in zip(rows, rows[1:]) if b.level > a.level)
    ranked = sorted(whole, key=lambda sid: (-alerts(whole[sid]), -sum(len(r.heard) for r in whole[sid]), sid))
    return ranked[:n]


def run_sample(track_map: TrackMap, map_file: str, lines: list[Line], spec: TaskSpec,
               n_trams: int, alerts_dir: Path) -> tuple[list[Comparison], float]:
    """The task with its trace (no crashes), then the chosen trams through the graph."""
    spec = replace(spec, faults=replace(spec.faults, crash_per_h=0.0))
    without = run_task(track_map, lines, spec, system=False)
    traces: dict[int, list[TraceRow]] = {}
    t0 = time.perf_counter()
    run_task(track_map, lines, spec, system=True, given=without.applied, trace=traces)
    chain_s = time.perf_counter() - t0
    return [replay_tram(map_file, sid, traces[sid], alerts_dir / str(sid), running_side=spec.running_side)
            for sid in choose(traces, n_trams)], chain_s


def table(results: list[Comparison]) -> str:
    rows = ['| tram | ticks | same level | same judged | alerts chain / graph | onsets equal | CAMs | '
            'graph wall [s] |', '|---|---|---|---|---|---|---|---|']
    for r in results:
        rows.append(f'| {r.station_id} | {r.ticks} | {r.same_level / max(r.ticks, 1):.2%} | '
                    f'{r.same_judged / max(r.ticks, 1):.2%} | {len(r.chain_alerts)} / {len(r.graph_alerts)} | '
                    f'{"yes" if r.chain_alerts == r.graph_alerts else "no"} | {r.cams} | {r.wall_s:.0f} |')
    ticks = sum(r.ticks for r in results)
    rows.append(f'| all | {ticks} | {sum(r.same_level for r in results) / max(ticks, 1):.2%} | '
                f'{sum(r.same_judged for r in results) / max(ticks, 1):.2%} | '
                f'{sum(len(r.chain_alerts) for r in results)} / {sum(len(r.graph_alerts) for r in results)} | '
                f'{sum(r.chain_alerts == r.graph_alerts for r in results)} of {len(results)} | '
                f'{sum(r.cams for r in results)} | {sum(r.wall_s for r in results):.0f} |')
    return '\n'.join(rows)


def main(args: list[str] | None = None) -> int:
    from rcas_common.paths import ostrava_map_path
    from rcas_common.track_map import load_map
    from rcas_sim.lines import city_lines

    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--seed', type=int, default=11)
    p.add_argument('--task-s', type=float, default=120.0)
    p.add_argument('--warmup-s', type=float, default=30.0)
    p.add_argument('--trams', type=int, default=4, help='how many trams to replay through the graph')
    p.add_argument('--lines', default='', help='only these lines (comma separated refs); default all')
    p.add_argument('--out', type=Path, default=Path('out/graph_sample'), help="the graph's alert tones")
    ns = p.parse_args(args)
    path = ostrava_map_path()
    if not Path(path).exists():
        print(f'graph-sample: the Ostrava map is not here ({path})', file=sys.stderr)
        return 2
    track_map = load_map(path)
    lines = city_lines(track_map)
    spec = TaskSpec(ns.seed, ns.task_s, ns.warmup_s, faults=Faults(),
                    refs=tuple(x for x in ns.lines.split(',') if x))
    results, chain_s = run_sample(track_map, str(path), lines, spec, ns.trams, ns.out)
    print(f'task seed {ns.seed}, {ns.task_s:.0f} s: the chains of every tram in {chain_s:.0f} s; '
          f'{len(results)} trams through the graph')
    print(table(results))
    for r in results:
        kinds = Counter((c, g) for _, c, g, _, _ in r.differ)
        if r.differ:
            t, c, g, cs, gs = r.differ[0]
            print(f'tram {r.station_id}: {len(r.differ)} ticks differ {dict(kinds)}; first at {t:.1f} s: '
                  f'chain {c} ({cs}) / graph {g} ({gs})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
