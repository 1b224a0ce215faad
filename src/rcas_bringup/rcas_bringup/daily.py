"""Daily operation with the graph in the loop: is the warning quiet when nothing is wrong?

A warning that sounds at every stop is switched off by its drivers. These scenes
are a tram's ordinary day: a line with stops every 400-600 m and dwell times of
20-60 s, trams bunching and queueing two and three at a stop (drawing up at a
service braking of 0.8-1.3 m/s^2, stopping 1.5-3 m behind, creeping up at
1-2 m/s when the one ahead moves up), leaders departing, trams meeting at a
facing and at a trailing switch, trams passing on the parallel track, a depot
yard at 15 km/h. Every tram is driven on sight by the same driver model; mine
runs the real node graph on noisy sensors (GNSS errors correlated over 30 s),
the others send CAMs at the ETSI generation rates (EN 302 637-2), of which 0-30 %
are lost, with 2-3 s gaps. My driver obeys a WARNING (brakes t_r after it).

Scored per scene and for the suite: WARNINGs and CAUTIONs per tram-hour (each
counted when it starts), the share of decisions that could not judge, and the
least true gap to the tram ahead.

    ./rcas closed-loop --suite daily [--scene NAME] [--bags out/daily]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rcas_bringup import sensors
from rcas_bringup.bags import write_bag
from rcas_bringup.closed_loop import DEPLOYED, T0, graph_loop
from rcas_bringup.tram import MAP_NODES, merge_overrides
from rcas_collision.decision import LEVEL_CAUTION, LEVEL_WARNING
from rcas_common import ros
from rcas_common.paths import OSTRAVA_RUNNING_SIDE
from rcas_common.track_map import Leg, TrackMap, default_map_path, load_map
from rcas_sim.lines import Route, route_path
from rcas_sim.readings import TramSensors
from rcas_sim.traffic import TRAM_LENGTH_M, Driver, Traffic, TramPlan
from rcas_v2x_bridge.its import CamGenState, Kinematics, cam_due

# Every tram's receiver: errors correlated over 30 s (Gauss-Markov, 2 m per axis) plus 0.5 m
# of white noise. The others' CAMs carry their estimate (a point on their track, as the bridge
# sends it from TramState), off along the track by an error of the same model, 1.5 m, and report
# it as a 95 % confidence of 2 sigma.
GNSS_STD_M, GNSS_TAU_S, GNSS_WHITE_M = 2.0, 30.0, 0.5
CAM_STD_M = 1.5


# One tram of a scene: where it drives, when it sets off, where it stops (the traffic core's plan)
Tram = TramPlan


@dataclass(frozen=True)
class Scene:
    name: str
    map_file: str                    # '' : the bundled depot track
    trams: tuple[Tram, ...]          # mine first
    duration_s: float
    note: str = ''
    running_side: str = ''           # the network's (the estimator's running_side)


class Fleet(Traffic):
    """The true motion of every tram of a scene, each driven on sight (the traffic core of
    rcas_sim, without merge signalling: the scenes meet at merges on purpose), and the CAMs
    the others send."""

    def __init__(self, track_map: TrackMap, scene: Scene, seed: int, gnss_tau_s: float = GNSS_TAU_S) -> None:
        super().__init__(track_map, scene.trams, merges=False)
        self.scene = scene
        self.rng = np.random.default_rng(seed + 101)
        self._phi = math.exp(-0.1 / gnss_tau_s)
        # each tram's own receiver error (Gauss-Markov per axis): what its CAMs report
        self._bias = [self.rng.normal(0.0, CAM_STD_M, 2) for _ in scene.trams]
        self._gen = [CamGenState() for _ in scene.trams]
        self._quiet_until = [-math.inf for _ in scene.trams]   # a CAM gap

    def cams(self) -> list[tuple[int, float, float, float, float, float]]:
        """The CAMs the other trams send now (ETSI generation rules, with loss and gaps):
        (station, lat, lon, heading, speed, acceleration)."""
        out = []
        q = CAM_STD_M * math.sqrt(1.0 - self._phi * self._phi)
        for i in range(1, len(self.scene.trams)):
            tr, m = self.scene.trams[i], self.motion[i]
            self._bias[i] = self._phi * self._bias[i] + self.rng.normal(0.0, q, 2)
            if not self.present(i):
                continue
            tid, s, direction = self.place(i)
            p = self.map.point_at(tid, s, direction)
            x, y, _ = self.map.xy_at(tid, s)
            # an RCAS tram sends its estimate: a point on its track, off by its along-track error
            err = float(self._bias[i][0]) + self.rng.normal(0.0, GNSS_WHITE_M)
            s_cam = min(max(s + direction * err, 0.0), self.map.tracks[tid].length_m)
            q_ = self.map.point_at(tid, s_cam, direction)
            lat, lon = q_.latitude_deg, q_.longitude_deg
            send, self._gen[i] = cam_due(self._gen[i], self.t, Kinematics(x, y, p.heading_deg, m.v))
            if self.t >= self._quiet_until[i] and self.rng.random() < tr.gaps_per_min / 600.0:
                self._quiet_until[i] = self.t + self.rng.uniform(2.0, 3.0)
            if not send or self.t < self._quiet_until[i] or self.rng.random() < tr.cam_loss:
                continue
            out.append((tr.station_id, lat, lon, p.heading_deg, m.v, m.a))
        return out


@dataclass
class DailyResult:
    scene: str
    hours: float
    warnings: int = 0
    cautions: int = 0
    ticks: int = 0
    degraded: int = 0
    least_gap_m: float = math.inf
    collisions: int = 0
    stops_served: int = 0
    queued_s: float = 0.0      # my tram standing within 5 m behind another
    events: list[tuple[float, int, str]] = field(default_factory=list)   # (t, level, status)
    # per tick: (t, my true speed, true gap, level, judged, status, gap, margin, d_s widened, d_br,
    # reaction distance) as the driver saw them
    trace: list[tuple] = field(default_factory=list)
    recorded: int = 0

    @property
    def degraded_share(self) -> float:
        return self.degraded / self.ticks if self.ticks else 0.0


def run_scene(track_map: TrackMap, scene: Scene, *, seed: int = 7, bag: Path | None = None,
              overrides: dict[str, Sequence[str]] | None = None, namespace: str = '/tram_1',
              station_id: int = 1001, gnss_std_m: float = GNSS_STD_M, gnss_tau_s: float = GNSS_TAU_S,
              reaction_time_s: float = 1.0) -> DailyResult:
    """Run one scene with my tram's node graph judging; count what the driver heard."""
    extra: dict[str, list[str]] = {}
    tid0, _, dir0 = scene.trams[0].route.place(scene.trams[0].start_d)
    extra['estimator'] = [f'track_id:={tid0}', f'driving_direction:={dir0}']
    if scene.running_side:
        extra['estimator'].append(f'running_side:={scene.running_side}')
    if scene.map_file:
        for node in MAP_NODES:
            extra.setdefault(node, []).append(f'map_file:={scene.map_file}')
    overrides = merge_overrides(merge_overrides(DEPLOYED, overrides), extra)
    fleet = Fleet(track_map, scene, seed, gnss_tau_s)
    while fleet.t < scene.trams[0].depart_s - 1e-9 and scene.trams[0].enters_at_departure:
        fleet.advance()     # the trams before mine: my day starts when I leave the terminus
    end_s = fleet.t + scene.duration_s
    # my receiver: the same error model as the others'
    mine = TramSensors(np.random.default_rng(seed), gnss_std_m, gnss_tau_s, GNSS_WHITE_M)
    out = DailyResult(scene.name, scene.duration_s / 3600.0)
    inputs: list[tuple[str, int, Any]] = []
    with graph_loop(namespace, None, overrides, bag is not None, station_id) as loop:
        last_level, k = 0, 0
        while fleet.t < end_s - 1e-9:
            t_unix = T0 + fleet.t
            ns = int(round(t_unix * 1e9))
            me = fleet.motion[0]
            tid, s, direction = fleet.place(0)
            (lat, lon), speed, accel = mine.read(track_map, fleet.t, k, tid, s, direction, me.v, me.a)
            msgs: list[tuple[str, int, Any]] = [
                (f'{namespace}/gnss/fix', ns, sensors.gnss_fix(t_unix, lat, lon, gnss_std_m)),
                (f'{namespace}/imu/data', ns, sensors.imu_accel(t_unix, accel, 0.3))]
            if speed is not None:
                msgs.append((f'{namespace}/tacho/twist', ns, sensors.tacho_speed(t_unix, speed)))
            for sid, clat, clon, heading, v, a in fleet.cams():
                msgs.append((ros.RADIO_FRAME_TOPIC, ns + 1_000_000, sensors.cam_frame(sensors.tram_cam(
                    t_unix, sid, clat, clon, heading, v, TRAM_LENGTH_M, accel_mps2=a,
                    position_confidence_m=2.0 * CAM_STD_M, speed_confidence_mps=0.4))))
            gap, _, _ = fleet.ahead(0)
            msgs.append((f'{namespace}/truth/state', ns, sensors.ground_truth(
                t_unix, tid, s, me.v, me.a, gap if math.isfinite(gap) else math.nan)))
            inputs += msgs
            loop.deliver(msgs)
            latest = loop.latest
            level = latest.level if latest is not None else 0
            if latest is not None:
                out.trace.append((fleet.t, me.v, gap, level, latest.judged, latest.status, latest.gap_m,
                                  latest.margin_m, latest.safety_margin_m, latest.braking_distance_m,
                                  latest.reaction_distance_m))
            out.ticks += 1
            if latest is not None and not latest.judged:
                out.degraded += 1
            if level == LEVEL_WARNING and last_level < LEVEL_WARNING:
                out.warnings += 1
                out.events.append((fleet.t, level, latest.status))
                me.brake_until_stop_at = min(me.brake_until_stop_at, fleet.t + reaction_time_s)
            elif level == LEVEL_CAUTION and last_level < LEVEL_CAUTION:
                out.cautions += 1
                out.events.append((fleet.t, level, latest.status))
            last_level = level
            out.collisions += gap < 0.0 <= out.least_gap_m    # the first tick of a collision
            out.least_gap_m = min(out.least_gap_m, gap)
            if me.v == 0.0 and gap < 5.0:
                out.queued_s += 0.1
            fleet.advance()
            k += 1
        out.stops_served = fleet.motion[0].stop
        if bag is not None:
            out.recorded = write_bag(bag, sorted(inputs + list(loop.player.recorded), key=lambda m: m[1]))
    return out


# -- the scenes -----------------------------------------------------------------------------

def stops_along(route: Route, rng: np.random.Generator, first_m: float = 300.0,
                dwell_s: tuple[float, float] = (20.0, 60.0)) -> tuple[tuple[float, float], ...]:
    """Stops every 400-600 m (uniform) from ``first_m``, each with a dwell time of 20-60 s."""
    out, d = [], first_m
    while d < route.length_m - 100.0:
        out.append((d, float(rng.uniform(*dwell_s))))
        d += float(rng.uniform(400.0, 600.0))
    return tuple(out)


def _driver(rng: np.random.Generator, line_kmh: float = 40.0) -> Driver:
    return Driver(line_speed_mps=line_kmh / 3.6, service_decel_mps2=float(rng.uniform(0.8, 1.3)),
                  standstill_gap_m=float(rng.uniform(1.5, 3.0)), creep_speed_mps=float(rng.uniform(1.0, 2.0)))


def depot_scene(seed: int = 7) -> Scene:
    """A depot yard (the bundled depot track, no data needed): two trams stabled nose to tail
    at the far end, a third drawing up behind them; I follow at 15 km/h, draw up behind it and
    stop 1.5-3 m short; then the first one leaves the yard and the queue closes up."""
    rng = np.random.default_rng(seed)
    track = load_map(default_map_path()).tracks['depot_1'].length_m
    route = Route((Leg('depot_1', 1, 0.0, track),), (0.0,))
    yard = [_driver(rng, 15.0) for _ in range(4)]
    front = track - 60.0
    return Scene('depot_yard_15kmh', '', (
        Tram(1001, route, 40.0, 0.0, driver=yard[0], cam_loss=0.3, gaps_per_min=2.0),
        Tram(1011, route, front, 150.0, driver=yard[1], cam_loss=0.3, gaps_per_min=2.0),
        Tram(1012, route, front - TRAM_LENGTH_M - 2.5, 160.0, driver=yard[2], cam_loss=0.3, gaps_per_min=2.0),
        Tram(1013, route, 300.0, 0.0, driver=yard[3], cam_loss=0.3, gaps_per_min=2.0),
    ), 240.0, 'stabled trams, one drawing up, me behind it; 30 % CAM loss, 2 gaps a minute')


def _beside(track_map: TrackMap, line: Route, other: Route, within_m: float = 8.0) -> tuple[float, float]:
    """The longest stretch (path distances on ``other``) that runs within ``within_m`` of the line."""
    mine = {leg.track_id for leg in line.legs}
    best, run = (0.0, 0.0), None
    for d in np.arange(0.0, other.length_m, 20.0):
        tid, s, _ = other.place(float(d))
        x, y, _ = track_map.xy_at(tid, s)
        near = min(track_map.project_on(t, x, y).distance_m for t in mine) < within_m
        if near and run is None:
            run = float(d)
        if (not near or d + 20.0 >= other.length_m) and run is not None:
            if d - run > best[1] - best[0]:
                best = (run, float(d))
            run = None
    return best


def ostrava_scenes(track_map: TrackMap, map_file: str, seed: int = 7, ref: str = '11') -> list[Scene]:
    """Daily operation on DPO route 11 of the Ostrava map (OSM, ODbL: read from ../shared/data)."""
    from rcas_bringup.network_scenario import switch_passages

    rng = np.random.default_rng(seed)
    full = route_path(track_map, ref)
    line = full.cut(0.0, min(full.length_m, 6000.0))
    stops = stops_along(line, rng)
    scenes = []
    # bunching: three trams 40 s apart with the same stops; dwell times differ, so they catch
    # up and queue behind each other at the stops; CAM loss 0 / 10 / 30 %
    for loss in (0.0, 0.1, 0.3):
        trams = []
        for n in range(3):
            dwell = tuple((d, float(rng.uniform(20.0, 60.0))) for d, _ in stops)
            trams.append(Tram(1001 + (2 - n) * 10, line, 0.0, 40.0 * n, dwell, _driver(rng, 50.0), loss,
                              1.0 if loss else 0.0, enters_at_departure=True))
        trams.reverse()    # mine (the last to leave) first
        scenes.append(Scene(f'line_{ref}_bunching_loss{int(loss * 100)}', map_file, tuple(trams), 600.0,
                            'three trams 40 s apart, stops every 400-600 m, dwell 20-60 s'))
    # a queue of three at a stop: the first dwells 90 s, the other two draw up behind it
    q_stop = stops[1][0]
    trams = [Tram(1031, line, 0.0, 0.0, ((stops[0][0], 20.0), (q_stop, 90.0)) + stops[2:], _driver(rng, 50.0), 0.1,
                  enters_at_departure=True),
             Tram(1032, line, 0.0, 15.0, stops, _driver(rng, 50.0), 0.1, enters_at_departure=True),
             Tram(1001, line, 0.0, 30.0, stops, _driver(rng, 50.0), 0.1, enters_at_departure=True)]
    scenes.append(Scene(f'line_{ref}_queue_of_three', map_file, tuple(reversed(trams)), 420.0,
                        'the first tram dwells 90 s at the second stop: a queue of three, then it departs'))
    # passing on the parallel track: four trams the other way, 600 m apart, over the stretch
    # where the route's other track runs beside mine
    # (its longest drivable path over the route's ways that are not mine: the double track's other)
    other_way = route_path(track_map, ref, frozenset(leg.track_id for leg in line.legs))
    beside = _beside(track_map, line, other_way)
    back = []
    for n in range(4):
        back.append(Tram(1041 + n, other_way, beside[0], 40.0 * n, (), _driver(rng, 50.0), 0.1,
                         enters_at_departure=True))
    scenes.append(Scene(f'line_{ref}_parallel_passes', map_file, (
        Tram(1001, line, 0.0, 0.0, stops, _driver(rng, 50.0), 0.1), *back), 480.0,
        'four trams the other way on the double track (3-6 m beside)'))
    # a facing switch: the tram ahead turns off at it, I go straight on
    passages = [p for p in switch_passages(track_map, line) if 300.0 < p.d_toe < 5000.0 and p.max_separation_m > 6.0]
    if passages:
        sw = passages[0]
        k = next(i for i, s0 in enumerate(line.starts) if abs(s0 - sw.d_toe) < 1e-6)
        turn = sw.other_tracks[0]
        direction = next(d for t, d in track_map.successors(line.legs[k - 1].track_id, line.legs[k - 1].direction)
                         if t == turn)
        legs, starts, d = list(line.legs[:k]), list(line.starts[:k]), sw.d_toe
        while d < sw.d_toe + 1500.0:      # and on, 1.5 km beyond the switch
            length = track_map.tracks[turn].length_m
            legs.append(Leg(turn, direction, 0.0 if direction > 0 else length, length if direction > 0 else 0.0))
            starts.append(d)
            d += length
            nexts = [n for n in track_map.successors(turn, direction) if n[0] not in {leg.track_id for leg in legs}]
            if not nexts:
                break
            turn, direction = nexts[0]
        away = Route(tuple(legs), tuple(starts))
        turn = legs[k].track_id
        first = max(sw.d_toe - 500.0, 0.0)
        scenes.append(Scene(f'line_{ref}_facing_switch', map_file, (
            Tram(1001, line, first, 15.0, (), _driver(rng, 40.0), 0.1, enters_at_departure=True),
            Tram(1051, away, first, 0.0, (), _driver(rng, 40.0), 0.1)), 120.0,
            f'the tram ahead turns off onto {turn} at a facing switch, I go straight on'))
    # a trailing switch: a tram from the other track merges in ahead of me (signalled first)
    for k in range(1, len(line.legs)):
        leg = line.legs[k]
        if not 500.0 < line.starts[k] < 5000.0:
            continue
        joining = [(t, d) for t, d in track_map.predecessors(leg.track_id, leg.direction)
                   if t != line.legs[k - 1].track_id]
        if not joining:
            continue
        tid, direction = joining[0]
        # its run-in: back from the merge over the tracks it comes from, 300 m
        run_in: list[Leg] = []
        got = 0.0
        while got < 300.0:
            length = track_map.tracks[tid].length_m
            take = min(length, 300.0 - got)
            run_in.insert(0, Leg(tid, direction, length - take if direction > 0 else take,
                                 length if direction > 0 else 0.0))
            got += take
            before = track_map.predecessors(tid, direction)
            if not before:
                break
            tid, direction = before[0]
        starts, d = [], 0.0
        for piece in run_in:
            starts.append(d)
            d += piece.length_m
        merged = Route(tuple(run_in) + line.legs[k:],
                       tuple(starts) + tuple(s - line.starts[k] + got for s in line.starts[k:]))
        tid = run_in[-1].track_id
        scenes.append(Scene(f'line_{ref}_trailing_switch', map_file, (
            Tram(1001, line, line.starts[k] - 400.0, 0.0, (), _driver(rng, 40.0), 0.1),
            Tram(1061, merged, 0.0, 0.0, (), _driver(rng, 40.0), 0.1)), 120.0,
            f'a tram from {tid} merges in ahead of me onto {leg.track_id}'))
        break
    return [replace(sc, running_side=OSTRAVA_RUNNING_SIDE) for sc in scenes]


def suite(seed: int = 7) -> list[Scene]:
    """Every daily scene this machine has the data for."""
    from rcas_common.paths import ostrava_map_path

    scenes = [depot_scene(seed)]
    if ostrava_map_path().exists():
        scenes += ostrava_scenes(load_map(ostrava_map_path()), str(ostrava_map_path()), seed)
    return scenes


def print_table(results: list[DailyResult]) -> None:
    print('| scene | tram-hours | stops served | queued [s] | WARNING | CAUTION | degraded | least gap [m] |')
    print('|---|---|---|---|---|---|---|---|')
    for r in results:
        print(f'| {r.scene} | {r.hours:.3f} | {r.stops_served} | {r.queued_s:.0f} | {r.warnings} | {r.cautions} | '
              f'{100 * r.degraded_share:.2f} % | {r.least_gap_m:.2f} |'.replace('| inf |', '| — |'))
    hours = sum(r.hours for r in results)
    ticks = sum(r.ticks for r in results)
    print(f'suite: {hours:.2f} tram-hours, {sum(r.warnings for r in results) / hours:.1f} WARNING and '
          f'{sum(r.cautions for r in results) / hours:.1f} CAUTION per tram-hour, degraded '
          f'{100 * sum(r.degraded for r in results) / ticks:.2f} % of decisions, '
          f'{sum(r.collisions for r in results)} collisions')


def main(names: Sequence[str] | None = None, list_only: bool = False, bags: Path | None = None,
         seed: int = 7) -> int:
    """Run the daily suite (or the named scenes); print the table. 1 on a collision."""
    chosen = [s for s in suite(seed) if not names or s.name in names]
    if list_only:
        print('\n'.join(f'{s.name}: {s.note}' for s in chosen))
        return 0
    results = []
    for s in chosen:
        r = run_scene(load_map(s.map_file or default_map_path()), s, seed=seed,
                      bag=bags / s.name if bags else None)
        for t, level, status in r.events:
            print(f'{s.name} {t:7.1f} s: {"WARNING" if level == LEVEL_WARNING else "CAUTION"} {status}')
        results.append(r)
    print_table(results)
    return 1 if any(r.collisions for r in results) else 0
