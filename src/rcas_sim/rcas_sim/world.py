"""One Monte Carlo task: the whole city for a while, every tram running its RCAS chain.

A task draws its hazards and faults from its seed, then runs the city twice on the same
timetable and the same hazards: once as it is (each tram's chain judging, a warned driver
braking after his reaction time) and once without the system (no chain, nobody warned),
which says where the hazards would have led to collisions. Both runs are identical until
the first warning is obeyed.

Hazards (per tram-hour of service, Poisson, each at a random moment of a tram in service):

* ``sudden_stop``: the tram brakes at 2.5 m/s^2 to a standstill (an obstacle, a pedestrian),
  then stands 20 s;
* ``inattentive``: the driver does not brake for the tram ahead for ``inattentive_s``
  (stops, signals and curves he still keeps) unless warned;
* ``runs_signal``: the driver does not stop at the next merge's signal.

Faults: GNSS outages (10-60 s), multipath jumps (20-50 m for 1 s), tachograph slip
(+3 m/s for 2 s), and a crash of a tram's RCAS (its chain restarts from nothing after 5-20 s;
meanwhile it neither sends CAMs nor judges), per tram-hour. Sensors: GNSS 10 Hz with an
error correlated over 30 s (Gauss-Markov, 2 m per axis, plus 0.5 m white), tachograph 2 Hz
(0.2 m/s), IMU 10 Hz (0.3 m/s^2). Drivers react to a WARNING after a log-normal reaction
time (median 0.9 s, 10 % above 1.3 s), then brake as the decision assumes they do: the
tram type's braking (the braking model's stopping distance at that speed, as a constant
deceleration); while it sounds they do not move off or pick up speed.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from rcas_collision.decision import LEVEL_CAUTION, LEVEL_WARNING
from rcas_common.paths import OSTRAVA_RUNNING_SIDE
from rcas_common.track_map import TrackMap
from rcas_estimator.estimator import Estimate
from rcas_sim.chain import ChainConfig, TramChain, braking as chain_braking
from rcas_sim.channel import DELAY_S, Channel
from rcas_sim.city import Timetable, city_plans
from rcas_sim.lines import Line, junctions
from rcas_sim.readings import TramSensors
from rcas_sim.traffic import DT_S, Traffic

FIX_COV = (4.0, 0.0, 4.0)   # what the receivers report: 2 m per axis
JUNCTION_M = 150.0        # decisions and events this close to a junction are counted at it
REACTION_TIME_S = 1.0     # t_r of the last moment a warning could still come (the decision's)
HISTORY_S = 120.0


@dataclass(frozen=True)
class Hazards:
    """What goes wrong with drivers: at moments that invite it, and at random ones.

    Per opportunity (the share of them in which it happens): a tram drawing up behind a
    slower one (at more than 5 m/s, 3 m/s faster, within 150 m) whose driver does not brake
    for it; a tram followed within 80 m (both above 5 m/s) that stops suddenly; a tram
    approaching a merge held by another (within 100 m of its signal) that runs the signal.
    Per tram-hour: the same at random moments.
    """

    inattentive_per_approach: float = 0.05
    sudden_stop_per_followed: float = 0.05
    runs_signal_per_red: float = 0.05
    sudden_stop_per_h: float = 0.0
    inattentive_per_h: float = 0.0
    inattentive_s: float = 120.0
    runs_signal_per_h: float = 0.0


@dataclass(frozen=True)
class Faults:
    gnss_outage_per_h: float = 1.0
    multipath_per_h: float = 2.0
    slip_per_h: float = 1.0
    crash_per_h: float = 0.1


@dataclass(frozen=True)
class TaskSpec:
    seed: int
    duration_s: float = 600.0
    warmup_s: float = 60.0          # not scored: the chains start, the traffic settles
    headway_s: float = 480.0
    hazards: Hazards = Hazards()
    faults: Faults = Faults()
    refs: tuple[str, ...] = ()      # lines to run (empty: all)
    running_side: str = OSTRAVA_RUNNING_SIDE   # the estimators' running_side: Ostrava's


@dataclass
class Event:
    t: float
    tram: int           # station id
    kind: str
    other: int = 0
    value: float = math.nan
    detail: str = ''
    junction: int = -1  # the junction within JUNCTION_M where it happened (-1: none)
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TraceRow:
    """One tram's tick as its chain saw it: what went in and what it decided (the inputs a
    node graph is given to judge the same tick)."""

    t: float
    fix: tuple[float, float] | None       # lat, lon; None: no fix (an outage)
    speed_mps: float | None               # the tachograph, when it reads
    accel_mps2: float | None
    heard: tuple[bytes, ...]              # the CAMs (UPER bytes) received this tick, before sensing
    level: int
    judged: bool
    collision_type: int
    other_station_id: int
    status: str
    started: tuple[str, int] | None = None   # the chain (re)started this tick on (track, direction)


@dataclass(frozen=True)
class WatchRow:
    """One watched tram's tick: the truth, its estimate, the CAM it last heard of the tram
    ahead (truly ahead), and what it decided (to explain one conflict)."""

    t: float
    speed_mps: float               # true
    accel_mps2: float
    gap_m: float                   # true: my front to the rear of the tram ahead
    ahead: int                     # its station id (0: none)
    distracted: bool               # the driver does not brake for the tram ahead
    est_track: str
    est_gap_s_m: float             # the estimate's s on its track
    est_speed_mps: float
    est_accel_mps2: float
    branch_probability: float
    position_std_m: float
    cam_age_s: float               # of the last CAM heard from the tram ahead (nan: none)
    cam_speed_mps: float
    level: int
    judged: bool
    judged_gap_m: float            # the decision's gap to the tram it judged worst
    margin_m: float
    braking_m: float
    reaction_m: float
    safety_m: float                # d_s plus the uncertainty widening applied
    status: str
    ahead_track: str = ''          # the tram ahead: its true track, its own estimate's,
    ahead_est_track: str = ''      # and the track nearest its last CAM's position
    cam_track: str = ''
    cam_offset_m: float = math.nan  # that CAM position's distance from the track I am on
    judged_other: int = 0            # the tram the decision judged worst (any kind: a flank's
    judged_speed_mps: float = math.nan   # merging tram too): its true speed and acceleration,
    judged_accel_mps2: float = math.nan
    judged_cam_speed_mps: float = math.nan   # and its last CAM's as I heard them
    judged_cam_accel_mps2: float = math.nan
    judged_cam_age_s: float = math.nan


@dataclass
class TaskResult:
    spec: dict
    tram_hours: float = 0.0
    decisions: int = 0
    degraded: int = 0
    warnings: list[Event] = field(default_factory=list)
    cautions: list[Event] = field(default_factory=list)
    collisions: list[Event] = field(default_factory=list)          # with the system
    collisions_without: list[Event] = field(default_factory=list)  # the same hazards, no system
    hazards: list[Event] = field(default_factory=list)
    conflicts: list[dict] = field(default_factory=list)   # run without: each collision, its last moment
    junction_decisions: dict[int, int] = field(default_factory=dict)
    junction_degraded: dict[int, int] = field(default_factory=dict)
    cams_sent: int = 0
    cams_heard: int = 0
    opportunities: dict[str, int] = field(default_factory=dict)
    applied: list[tuple[float, int, str, float]] = field(default_factory=list)   # hazards at opportunities
    # run with the system, for the trams of the run without's conflicts: (t, d, v, gap, tram
    # ahead) of every tick (to judge a conflict on this run's own truth where the two differ)
    paths: dict[int, list[tuple[float, float, float, float, int]]] = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float = 0.0


def _watch_row(t: float, m, traffic: Traffic, i: int, sid: list[int], est, chains: dict[int, TramChain],
               d) -> WatchRow:
    chain = chains[i]
    gap, j, _ = traffic.ahead(i)
    ahead = sid[j] if j >= 0 else 0
    cam = chain.others.get(ahead)
    nan = math.nan
    its_est = chains[j].estimator.estimate(t) if j in chains else None
    cam_track, cam_offset = '', nan
    if cam is not None:
        tmap = traffic.map
        x, y = tmap.to_xy(cam.latitude_deg, cam.longitude_deg)
        cam_track = tmap.project_xy(x, y).track_id
        cam_offset = tmap.project_xy(x, y, (traffic.place(i)[0],)).distance_m
    return WatchRow(
        t, m.v, m.a, gap, ahead, t < m.distracted_until and not m.warned,
        est.track_id if est is not None else '', est.s_m if est is not None else nan,
        est.speed_mps if est is not None else nan, est.acceleration_mps2 if est is not None else nan,
        est.branch_probability if est is not None else nan,
        math.sqrt(max(est.covariance[0], 0.0)) if est is not None else nan,
        t - cam.t if cam is not None else nan, cam.speed_mps if cam is not None else nan,
        d.level, d.judged, d.gap_m, d.margin_m, d.braking_distance_m, d.reaction_distance_m,
        d.safety_margin_m, d.status, traffic.place(j)[0] if j >= 0 else '',
        its_est.track_id if its_est is not None else '', cam_track, cam_offset,
        *_judged_terms(t, d.other_station_id, traffic, sid, chain))


def _judged_terms(t: float, station: int, traffic: Traffic, sid: list[int], chain: TramChain) -> tuple:
    """(id, true speed, true acceleration, CAM speed, CAM acceleration, CAM age) of the tram a
    decision judged worst; NaN for what is not known."""
    nan = math.nan
    if station == 0 or station not in sid:
        return station, nan, nan, nan, nan, nan
    m = traffic.motion[sid.index(station)]
    cam = chain.others.get(station)
    if cam is None:
        return station, m.v, m.a, nan, nan, nan
    return station, m.v, m.a, cam.speed_mps, cam.accel_mps2, t - cam.t


def _poisson_times(rng: np.random.Generator, rate_per_h: float, t0: float, t1: float) -> list[float]:
    n = rng.poisson(rate_per_h * (t1 - t0) / 3600.0)
    return sorted(float(x) for x in rng.uniform(t0, t1, n))


def reaction_time_s(rng: np.random.Generator) -> float:
    """A driver's reaction to the tone: log-normal, median 0.9 s, 10 % above 1.3 s."""
    return float(min(max(rng.lognormal(math.log(0.9), 0.29), 0.4), 3.0))


@dataclass
class _Schedule:
    """What happens to whom and when, drawn once per task for both runs."""

    events: list[tuple[float, int, str, float]]   # (t, tram index, kind, value)

    @classmethod
    def draw(cls, n: int, spec: TaskSpec) -> _Schedule:
        rng = np.random.default_rng([spec.seed, 1])
        out: list[tuple[float, int, str, float]] = []
        h, f = spec.hazards, spec.faults
        for i in range(n):
            for kind, rate in (('sudden_stop', h.sudden_stop_per_h), ('inattentive', h.inattentive_per_h),
                               ('runs_signal', h.runs_signal_per_h), ('gnss_outage', f.gnss_outage_per_h),
                               ('multipath', f.multipath_per_h), ('slip', f.slip_per_h),
                               ('crash', f.crash_per_h)):
                for t in _poisson_times(rng, rate, spec.warmup_s, spec.duration_s):
                    value = {'gnss_outage': rng.uniform(10.0, 60.0), 'multipath': rng.uniform(20.0, 50.0),
                             'crash': rng.uniform(5.0, 20.0)}.get(kind, 0.0)
                    out.append((round(t, 1), i, kind, float(value)))
        out.sort()
        return cls(out)


def _latest_stop(rows_i: list, d_j: dict[float, float], j: int, stopping_m, reaction_time_s: float,
                 leader_d, t_cut: float = math.inf) -> float:
    """The latest row of tram i (t, d, v, gap, ahead) at which its driver, warned then, would
    still have stopped short of tram j: during his reaction time the tram goes on as its rows
    say (past ``t_cut``, at the speed and acceleration of ``t_cut``), then it brakes as
    ``stopping_m(v)`` says; ``leader_d(key, t_stop)`` is where tram j then is. Only rows up
    to ``t_cut`` with j ahead count. NaN: none."""
    at = {round(t, 1): (d, v) for t, d, v, _, _ in rows_i}
    key_cut = round(t_cut, 1) if math.isfinite(t_cut) else math.inf
    if math.isfinite(t_cut):
        d_c, v_c = at[key_cut]
        before = at.get(round(t_cut - DT_S, 1))
        a_c = (v_c - before[1]) / DT_S if before is not None else 0.0
    for t, d, _, gap, ahead in reversed(rows_i):
        key = round(t, 1)
        if t > t_cut + 1e-9 or ahead != j or key not in d_j or not math.isfinite(gap):
            continue
        key_r = round(t + reaction_time_s, 1)
        if key_r <= key_cut and key_r in at:
            d_r, v_r = at[key_r]
        elif math.isfinite(t_cut):
            tau = key_r - key_cut
            v_r = max(v_c + a_c * tau, 0.0)
            d_r = d_c + 0.5 * (v_c + v_r) * tau
        else:
            continue   # (no row t_r later: the collision came within t_r of t)
        t_stop = key_r + 2.0 * stopping_m(v_r) / max(v_r, 0.1)
        if gap + (leader_d(key, t_stop) - d_j[key]) - (d_r - d) >= stopping_m(v_r):
            return float(t)
    return math.nan


def last_moment(history: dict[int, deque], i: int, j: int, d_j_end: float, stopping_m,
                reaction_time_s: float = REACTION_TIME_S) -> float:
    """The latest moment tram i's driver, warned then, would still have stopped short of tram j
    (which it ran into at its position ``d_j_end``), from the run without the system: during
    his reaction time the tram goes on as it did in that run (a braking under way for a stop
    or a curve goes on), then it brakes as the braking model says (``stopping_m(v)``). NaN
    when never in the history."""
    d_j = {round(t, 1): d for t, d, *_ in history.get(j, ())}
    return _latest_stop(list(history.get(i, ())), d_j, j, stopping_m, reaction_time_s,
                        leader_d=lambda key, t_stop: d_j_end)


def stopping_of(config: ChainConfig):
    """The braking model's stopping distance at v (the decision's d_br), as a function of v."""
    def stopping_m(v: float) -> float:
        return chain_braking(config, round(v, 1))[0] if v > 0.05 else 0.0
    return stopping_m


def same_course(without: dict, paths: dict[int, list], t: float, tolerance_m: float = 0.5) -> bool:
    """Whether a conflict's two trams were where the run without had them at ``t`` in the run
    with the system (``paths``: its rows of them), so that the run without's last moment holds
    for it. Both runs are the same until the first warning is obeyed, but a warning elsewhere
    may have sent the tram ahead on earlier or later (seed 27's 228.0 s: the tram ahead stood
    33 m further on, at its next stop)."""
    key = round(t, 1)
    for station, d_of in ((without['tram'], without['d_tram']), (without['other'], without['d_other'])):
        d_w = next((d for t_, d, *_ in paths.get(station, ()) if round(t_, 1) == key), None)
        if key not in d_of or d_w is None or abs(d_w - d_of[key]) > tolerance_m:
            return False
    return True


def last_moment_warned(rows_i: list, rows_j: list, j: int, t_w: float, stopping_m,
                       reaction_time_s: float = REACTION_TIME_S) -> float:
    """The latest moment up to his warning at ``t_w`` that tram i's driver, warned then, would
    still have stopped short of tram j, on the run with the system (``rows_i``, ``rows_j``:
    its rows of both, ``j``: tram j's station id). What a warning changed
    is left out: a reaction time reaching past ``t_w`` goes on at the speed and acceleration
    of ``t_w``; tram j is where it was when tram i would have stood. NaN when j was not
    ahead of it at ``t_w``: the warning was of another tram, and this conflict had not arisen
    (seed 27: warned at 241.0 s of a tram merging ahead, 6 s after the one it ran into in the
    run without had gone another way; judged by the last row that had it ahead, 397 m off,
    it was 6.3 s late)."""
    d_j = {round(t, 1): d for t, d, *_ in rows_j}
    key_w = round(t_w, 1)
    at_w = next((r for r in rows_i if round(r[0], 1) == key_w), None)
    if at_w is None or at_w[4] != j or not d_j:
        return math.nan
    t_end = max(d_j)
    return _latest_stop(rows_i, d_j, j, stopping_m, reaction_time_s, t_cut=t_w,
                        leader_d=lambda key, t_stop: d_j.get(round(min(t_stop, t_end), 1), d_j[key]))


def run_task(track_map: TrackMap, lines: list[Line], spec: TaskSpec, config: ChainConfig | None = None,
             system: bool = True, given: list[tuple[float, int, str, float]] | None = None,
             trace: dict[int, list[TraceRow]] | None = None, until_s: float | None = None,
             watch: dict[int, list[WatchRow]] | None = None, pairs: list[dict] | None = None,
             on_estimate: Callable[[float, int, tuple[str, float, int, float], Estimate | None], None] | None = None,
             ) -> TaskResult:
    """One task's run: with the system (``system``) or without it (the counterfactual).

    The run without finds the opportunities for hazards and draws them (``applied``); the
    run with the system is given those (``given``), at the same moments to the same trams,
    so both meet the same hazards however the warnings change the traffic afterwards.
    With ``trace``, every tram's ticks are appended to it (station id: rows); ``until_s``
    ends the run early (to look at one moment: the draws are those of the whole task);
    ``watch`` (station id: rows) records those trams' truth, estimate and decision per tick;
    ``pairs`` (the run without's conflicts) has the run with the system keep its rows of their
    trams (:attr:`TaskResult.paths`). ``on_estimate(t, station, (track, s, direction, v), est)``
    is called with each tram's truth and estimate every tick (a calibration check)."""
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    chosen = [ln for ln in lines if not spec.refs or ln.ref in spec.refs]
    plans = city_plans(track_map, chosen, Timetable(spec.headway_s, spec.duration_s), spec.seed)
    traffic = Traffic(track_map, plans)
    schedule = _Schedule.draw(len(plans), spec)
    rng = np.random.default_rng([spec.seed, 2])
    out = TaskResult(asdict(spec))
    config = config or ChainConfig.from_file()
    if config.estimator.running_side != spec.running_side:
        config = replace(config, estimator=replace(config.estimator, running_side=spec.running_side))

    stopping_m = stopping_of(config)
    channel = Channel(track_map, np.random.default_rng([spec.seed, 3]))
    chains: dict[int, TramChain] = {}
    sensors: dict[int, TramSensors] = {}
    down_until: dict[int, float] = {}
    level = [0] * len(plans)
    pending: list[tuple[int, bytes, np.ndarray]] = []
    ev = deque(sorted(schedule.events + list(given or ())))
    k = 0
    sid = [p.station_id for p in plans]
    index_of = {x: i for i, x in enumerate(sid)}
    nodes = junctions(track_map)
    history: dict[int, deque] = {}     # run without: (t, d, v, gap, tram ahead) of the last HISTORY_S
    approaching: set[int] = set()
    followed: set[int] = set()
    at_red: set[int] = set()
    h_rng = np.random.default_rng([spec.seed, 5])
    followers = {c['tram'] for c in pairs or ()}
    kept = {index_of[x] for c in pairs or () for x in (c['tram'], c['other']) if x in index_of}

    def opportunity(kind: str, i: int, share: float) -> None:
        out.opportunities[kind] = out.opportunities.get(kind, 0) + 1
        if h_rng.random() < share:
            # applied next tick, in this run as in the run with the system
            ev.appendleft((round(traffic.t + DT_S, 1), i, kind, 0.0))
            out.applied.append((round(traffic.t + DT_S, 1), i, kind, 0.0))

    def junction_of(x: float, y: float) -> int:
        if not len(nodes):
            return -1
        dist = np.hypot(nodes[:, 0] - x, nodes[:, 1] - y)
        j = int(np.argmin(dist))
        return j if dist[j] < JUNCTION_M else -1
    end_s = spec.duration_s if until_s is None else min(until_s, spec.duration_s)
    while traffic.t < end_s - 1e-9:
        t = traffic.t
        scored = t >= spec.warmup_s
        while ev and ev[0][0] <= t + 1e-9:
            _, i, kind, value = ev.popleft()
            if not traffic.present(i) or traffic.motion[i].crashed:
                continue
            m = traffic.motion[i]
            if kind == 'sudden_stop' and m.v > 3.0:
                traffic.emergency_stop(i, 2.5, stand_s=20.0)
            elif kind == 'inattentive':
                traffic.distract(i, t + spec.hazards.inattentive_s)
            elif kind == 'runs_signal':
                traffic.run_next_signal(i)
            elif i in sensors and kind == 'gnss_outage':
                sensors[i].outage_until = t + value
            elif i in sensors and kind == 'multipath':
                sensors[i].multipath_until = t + 1.0
                sensors[i].jump = rng.normal(0.0, 1.0, 2) / math.sqrt(2.0) * value
            elif i in sensors and kind == 'slip':
                sensors[i].slip_until = t + 2.0
            elif kind == 'crash' and system:
                down_until[i] = t + value
                chains.pop(i, None)
            else:
                continue
            if kind in ('sudden_stop', 'inattentive', 'runs_signal') or system:
                out.hazards.append(Event(t, sid[i], kind, value=value))
        present = [i for i in range(len(plans)) if traffic.present(i)]
        if scored:
            out.tram_hours += len(present) * DT_S / 3600.0
        if system:
            # the CAMs sent last tick arrive now
            heard: dict[int, list[bytes]] = {}
            if pending:
                xy = np.array([track_map.xy_at(*traffic.place(i)[:2])[:2] for i in present])
                lat_lon = track_map.to_latlon_many(xy)
                for sender, data, where in pending:
                    got, _, _ = channel.delivered(where[0], where[1], where[2], where[3], xy,
                                                  lat_lon[:, 0], lat_lon[:, 1])
                    for j, ok in zip(present, got, strict=True):
                        if ok and j != sender and j in chains:
                            chains[j].hear(t, data)
                            out.cams_heard += 1
                            if trace is not None:
                                heard.setdefault(j, []).append(data)
                pending = []
            for i in present:
                m = traffic.motion[i]
                if down_until.get(i, -math.inf) > t:
                    continue
                started = None
                tid, s, direction = traffic.place(i)
                x, y, _ = track_map.xy_at(tid, s)     # its front: the CAM's sender, the junction
                if i not in chains:
                    chains[i] = TramChain(track_map, sid[i], config, tid, direction)
                    sensors.setdefault(i, TramSensors(np.random.default_rng([spec.seed, 4, i])))
                    started = (tid, direction)
                fix, speed, accel = sensors[i].read(track_map, t, k, tid, s, direction, m.v, m.a)
                est = chains[i].sense(t, None if fix is None else (*fix, FIX_COV), speed, accel)
                if on_estimate is not None:
                    on_estimate(t, sid[i], (tid, s, direction, m.v), est)
                data = chains[i].cam(t, est)
                if data is not None:
                    lat, lon = track_map.to_latlon(x, y)
                    pending.append((i, data, np.array([x, y, lat, lon])))
                    out.cams_sent += 1
                d = chains[i].judge(t, est)
                if trace is not None:
                    trace.setdefault(sid[i], []).append(TraceRow(
                        t, None if fix is None else (float(fix[0]), float(fix[1])), speed, accel,
                        tuple(heard.get(i, ())), d.level, d.judged, d.collision_type, d.other_station_id,
                        d.status, started))
                if watch is not None and sid[i] in watch:
                    watch[sid[i]].append(_watch_row(t, m, traffic, i, sid, est, chains, d))
                node = junction_of(x, y)
                if scored:
                    out.decisions += 1
                    out.degraded += not d.judged
                    out.junction_decisions[node] = out.junction_decisions.get(node, 0) + 1
                    if not d.judged:
                        out.junction_degraded[node] = out.junction_degraded.get(node, 0) + 1
                rising = (d.level == LEVEL_WARNING and level[i] < LEVEL_WARNING) or \
                    (d.level == LEVEL_CAUTION and level[i] < LEVEL_CAUTION)
                if d.level == LEVEL_WARNING and level[i] < LEVEL_WARNING:
                    v_w = max(m.v, 0.1)
                    traffic.warn(i, reaction_time_s(rng), v_w * v_w / (2.0 * max(stopping_m(v_w), 0.1)))
                if d.sends_denm:
                    # nobody moves off while the tone sounds (a driver who did ran into a tram
                    # standing in a merge's fouling zone, warned of it for 11 s), nor while
                    # shown, standing, a tram that comes towards him
                    traffic.hold(i, t + DT_S + 1e-6)
                if rising and scored:
                    gap, j, _ = traffic.ahead(i)
                    # what the decision judged against the truth: its type and other tram, my
                    # estimate's track, the other's (its CAM's) track against where they are
                    o = index_of.get(d.other_station_id, -1)
                    o_est = chains[o].estimator.estimate(t) if o in chains else None
                    o_tid = traffic.place(o)[0] if o >= 0 else ''
                    extra = dict(type=d.collision_type, judged_other=d.other_station_id,
                                 judged_gap_m=d.gap_m, speed_mps=m.v,
                                 my_track_ok=est is not None and est.track_id == tid,
                                 other_track_ok=(o_est is not None and o >= 0 and o_est.track_id == o_tid),
                                 my_track=tid, my_est_track=est.track_id if est is not None else '',
                                 other_track=o_tid, other_est_track=o_est.track_id if o_est is not None else '')
                    (out.warnings if d.level == LEVEL_WARNING else out.cautions).append(Event(
                        t, sid[i], 'warning' if d.level == LEVEL_WARNING else 'caution',
                        sid[j] if j >= 0 else 0, gap, d.status, node, extra))
                level[i] = d.level
        for i in kept:
            if traffic.present(i):
                gap, j, _ = traffic.ahead(i) if sid[i] in followers else (math.nan, -1, 0.0)
                m = traffic.motion[i]
                out.paths.setdefault(sid[i], []).append((t, m.d, m.v, gap, sid[j] if j >= 0 else 0))
        if not system:
            followed_now = set()
            for i in present:
                gap, j, v_lead = traffic.ahead(i)
                m = traffic.motion[i]
                history.setdefault(i, deque(maxlen=int(HISTORY_S / DT_S))).append((t, m.d, m.v, gap, j))
                if m.crashed:
                    continue
                # An opportunity is its onset. The states are kept in the warm-up too: one
                # under way when scoring begins is none (drawn then, an inattentive driver 60 m
                # behind a standing tram was warned 0.8 s after scoring began and 0.2 s after
                # his last moment, seed 14's 34.0 s).
                h = spec.hazards
                # drawing up behind a slower tram
                if m.v > 5.0 and v_lead < m.v - 3.0 and gap < 150.0:
                    if i not in approaching:
                        approaching.add(i)
                        if scored:
                            opportunity('inattentive', i, h.inattentive_per_approach)
                elif gap > 200.0 or m.v < 1.0:
                    approaching.discard(i)
                # followed closely at speed: the one ahead
                if j >= 0 and gap < 80.0 and m.v > 5.0 and traffic.motion[j].v > 5.0:
                    followed_now.add(j)
                    if j not in followed:
                        followed.add(j)
                        if scored:
                            opportunity('sudden_stop', j, h.sudden_stop_per_followed)
                # at a red signal
                signal = traffic.signal_ahead(i)
                if signal is not None and signal - m.d < 100.0 and m.v > 3.0:
                    if i not in at_red:
                        at_red.add(i)
                        if scored:
                            opportunity('runs_signal', i, h.runs_signal_per_red)
                elif signal is None:
                    at_red.discard(i)
            followed &= followed_now
        n_before = len(traffic.collisions)
        traffic.advance()
        for c in traffic.collisions[n_before:]:
            tid, s, _ = traffic.place(c.a)
            x, y, _ = track_map.xy_at(tid, s)
            e = Event(c.t, sid[c.a], c.kind, sid[c.b], c.speed_mps, junction=junction_of(x, y))
            (out.collisions if system else out.collisions_without).append(e)
            if not system and c.t >= spec.warmup_s:
                out.conflicts.append(dict(t=c.t, tram=sid[c.a], other=sid[c.b], kind=c.kind,
                                          speed_mps=c.speed_mps, junction=e.junction,
                                          last_moment_s=last_moment(history, c.a, c.b, traffic.motion[c.b].d,
                                                                    stopping_m),
                                          d_tram={round(r[0], 1): r[1] for r in history.get(c.a, ())},
                                          d_other={round(r[0], 1): r[1] for r in history.get(c.b, ())}))
        k += 1
    out.wall_s = time.perf_counter() - t_wall
    out.cpu_s = time.process_time() - t_cpu
    return out
