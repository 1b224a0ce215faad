"""Track position on a network of tracks: switches, outages, outliers.

Each hypothesis is the paper's filter on x = [d, v, a], d the distance driven
along its own *path* through the track graph (a list of legs). When a path
reaches a switch whose toe it enters, it needs a branch:

* ``branch_rule='paper'`` -- the paper: one filter; at the switch take the
  branch nearest the latest fixes; when the next several fixes lie closer to
  another branch of that switch, reset the filter onto it.
* ``branch_rule='multi_hypothesis'`` -- one filter per branch, weighted by the
  GNSS likelihood of each fix (along-track innovation and cross-track offset);
  a hypothesis whose weight falls below a floor is dropped, and the branch is
  resolved when one hypothesis holds nearly all the weight. At the start the
  same mechanism settles the track (parallel tracks) and the driving direction.

Every measurement passes a chi-square gate on its innovation: a wheel-slip
speed spike or a multipath jump of tens of metres is rejected and counted.
Without GNSS the filter dead-reckons on the tachograph and IMU, its covariance
growing until the estimate is no longer valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from rcas_common.track_map import Projection, TrackMap
from rcas_estimator import kalman
from rcas_estimator.estimator import ACCEL, GNSS, SPEED, Estimate, EstimatorConfig, TrackEstimator
from rcas_estimator.kalman import FilterConfig, FilterState

CHI2_1DOF = 10.83  # p = 0.001
CHI2_1DOF_SPEED = 6.63  # p = 0.01: a wheel slip partly hidden by noise must not pass
CHI2_2DOF = 13.82
BRANCH_RULES = ('paper', 'multi_hypothesis')


@dataclass(frozen=True)
class PathLeg:
    """A leg of a hypothesis' path: track_id driven in direction from s_start, at path distance d_start."""

    track_id: str
    direction: int
    s_start: float
    d_start: float
    length: float

    @property
    def d_end(self) -> float:
        return self.d_start + self.length

    def s_at(self, d: float) -> float:
        return self.s_start + self.direction * (d - self.d_start)


@dataclass
class Hypothesis:
    legs: list[PathLeg]
    state: FilterState
    log_w: float = 0.0
    branch_d: float = -math.inf      # path distance of the last switch it branched at
    alternatives: list[list[PathLeg]] = field(default_factory=list)  # paper rule: other branches
    closer_count: dict[int, int] = field(default_factory=dict)
    gnss_misses: int = 0
    lateral_ema: float = 0.0  # running mean of the fixes' signed offset from its track (~1 s)

    def leg_at(self, d: float) -> PathLeg:
        for leg in reversed(self.legs):
            if d >= leg.d_start - 1e-9:
                return leg
        return self.legs[0]

    def place(self, d: float) -> tuple[str, float, int]:
        leg = self.leg_at(d)
        d = min(d, leg.d_end) if leg is self.legs[-1] else d
        return leg.track_id, leg.s_at(d), leg.direction


@dataclass(frozen=True)
class NetworkConfig:
    branch_rule: str = 'multi_hypothesis'
    init_radius_m: float = 15.0      # tracks this close to the first fix are candidates
    lookahead_m: float = 30.0        # paths are extended (and branched) this far ahead
    weight_floor: float = 1e-4       # hypotheses below this share are dropped
    resolved_share: float = 0.99     # the branch is resolved above this share
    max_hypotheses: int = 12
    outlier_share: float = 0.05      # robust likelihood: share of fixes that may be outliers
    paper_reset_fixes: int = 5       # paper rule: fixes closer to another branch before a reset
    relocalise_after: int = 30       # consecutive rejected fixes before starting again from GNSS
    birth_every: int = 10            # steps between looks for nearby tracks no hypothesis is on
    birth_radius_m: float = 10.0     # ... that close to the best estimate
    birth_share: float = 1e-3        # the prior share a new-born hypothesis starts with
    birth_offset_m: float = 1.5      # ... when the fixes have drifted this far to one side

    def __post_init__(self) -> None:
        if self.branch_rule not in BRANCH_RULES:
            raise ValueError(f'branch_rule must be one of {BRANCH_RULES}, got {self.branch_rule!r}')


class NetworkEstimator(TrackEstimator):
    """Sensor checks of :class:`TrackEstimator`, fusion on the track graph."""

    def __init__(self, track_map: TrackMap, config: EstimatorConfig,
                 network: NetworkConfig = NetworkConfig()) -> None:
        super().__init__(track_map, replace(config, track_id=''))
        self.net = network
        self.hyps: list[Hypothesis] = []
        self.known_direction = config.direction if config.track_id else 0
        self.start_track = config.track_id
        self.counters: dict[str, int] = {'branch resets (paper rule)': 0, 'relocalisations': 0,
                                         'hypotheses spawned': 0}

    # -- inputs ------------------------------------------------------------------

    def _gnss_value(self, lat_deg: float, lon_deg: float) -> tuple[float, float] | str:
        x, y = self.map.to_xy(lat_deg, lon_deg)
        if self.map.distance_to_nearest(x, y) > self.config.max_offtrack_m:
            return f'fix more than {self.config.max_offtrack_m:.0f} m off every track'
        return (x, y)

    def _filter_time(self) -> float:
        return self.hyps[0].state.t if self.hyps else -math.inf

    # -- fusion ------------------------------------------------------------------

    def _step(self, t: float, values: dict[str, object]) -> int:
        cfg = self.config.filter
        if not self.hyps:
            if GNSS not in values:
                return 0
            self._initialise(t, values)
            return 1
        for h in self.hyps:
            h.state = kalman.predict(h.state, t, cfg)
        self._extend_paths()
        if SPEED in values:
            self._scalar_update(kalman.V, float(values[SPEED]), cfg.var_v, SPEED, CHI2_1DOF_SPEED)
        if ACCEL in values:
            self._scalar_update(kalman.A, float(values[ACCEL]), cfg.var_a, ACCEL, CHI2_1DOF)
        if GNSS in values:
            self._gnss_update(*values[GNSS])
        self._steps += 1
        if self.net.branch_rule != 'paper' and self._steps % self.net.birth_every == 0:
            self._births()
        self._normalise()
        return 1

    _steps = 0

    def _births(self) -> None:
        """Spawn a hypothesis on every nearby track no hypothesis is on (a parallel track
        the start got wrong, say): without it one early mistake would be kept for good."""
        top = max(self.hyps, key=lambda h: h.log_w)
        if abs(top.lateral_ema) < self.net.birth_offset_m:
            return  # the fixes centre on our track: no reason to look for another
        tid, s, direction = top.place(top.state.s)
        x, y, i = self.map.xy_at(tid, s)
        heading = self.map.tracks[tid].heading[i] + (0.0 if direction > 0 else 180.0)
        taken = {h.place(h.state.s)[0] for h in self.hyps}
        candidates = self.map.nearby(x, y, self.net.birth_radius_m)
        if self._last_xy is not None:
            # where the fixes are, too: a wrong branch runs away from the right one
            candidates += self.map.nearby(*self._last_xy, self.net.birth_radius_m)
        for proj in candidates:
            if proj.track_id in taken:
                continue
            taken.add(proj.track_id)
            other = self.map.tracks[proj.track_id]
            _, _, j = self.map.xy_at(proj.track_id, proj.s_m)
            cos = math.cos(math.radians(other.heading[j] - heading))
            if abs(cos) < math.cos(math.radians(30.0)):
                continue  # a track crossing ours (bridge, crossing): not where we are going
            d_dir = 1 if cos > 0.0 else -1
            s0 = min(max(proj.s_m - d_dir * 60.0, 0.0), other.length_m)
            behind = abs(proj.s_m - s0)
            leg = PathLeg(proj.track_id, d_dir, s0, top.state.s - behind,
                          (other.length_m - s0) if d_dir > 0 else s0)
            P = top.state.P.copy()
            P[kalman.S, kalman.S] = max(P[kalman.S, kalman.S], self.config.filter.var_s)
            self.hyps.append(Hypothesis([leg], FilterState(top.state.t, top.state.x, P),
                                        top.log_w + math.log(self.net.birth_share)))
            self.counters['hypotheses spawned'] += 1

    def _initialise(self, t: float, values: dict[str, object], speed: float | None = None) -> None:
        x, y = values[GNSS]
        cfg = self.config.filter
        v0 = speed if speed is not None else float(values.get(SPEED, self._latest_speed or 0.0))
        if self.start_track:
            candidates = [self.map.project_xy(x, y, [self.start_track])]
        elif self.net.branch_rule == 'paper':
            candidates = [self.map.project_xy(x, y)]  # the paper: the nearest track
        else:
            candidates = self.map.nearby(x, y, self.net.init_radius_m) or [self.map.project_xy(x, y)]
        directions = (self.known_direction,) if self.known_direction else (1, -1)
        self.hyps = []
        for proj in candidates:
            for direction in directions:
                s_front = proj.s_m + direction * self.config.antenna_offset_m
                length = self.map.tracks[proj.track_id].length_m
                # The path starts up to 60 m behind the tram, so that every hypothesis
                # can place fixes that fall behind it (otherwise the direction whose
                # path happens to cover them wins by geometry alone).
                s0 = min(max(s_front - direction * 60.0, 0.0), length)
                behind = abs(s_front - s0)
                leg = PathLeg(proj.track_id, direction, s0, -behind,
                              (length - s0) if direction > 0 else s0)
                state = kalman.initial_state(t, 0.0, v0, float(values.get(ACCEL, 0.0)), cfg)
                # P0 = I (Table I) claims a 1 m position from a 5 m fix: on a network
                # that overconfidence lets a wrong track or direction win before the
                # first fixes have been averaged. Start s with the fix's own variance.
                P = state.P.copy()
                P[kalman.S, kalman.S] = max(P[kalman.S, kalman.S], cfg.var_s)
                self.hyps.append(Hypothesis([leg], FilterState(t, state.x, P)))
        self._normalise()

    def _extend_paths(self) -> None:
        """Grow each path ahead; branch hypotheses at diverging switches."""
        grown: list[Hypothesis] = []
        for h in self.hyps:
            todo = [h]
            while todo:
                g = todo.pop()
                last = g.legs[-1]
                if last.d_end >= g.state.s + self.net.lookahead_m:
                    grown.append(g)
                    continue
                nexts = self.map.successors(last.track_id, last.direction)
                if not nexts:
                    grown.append(g)  # a dead end: the path stops here
                    continue
                legs = [self._leg_after(last, tid, d) for tid, d in nexts]
                if len(legs) == 1 or self.net.branch_rule == 'paper':
                    pick = self._paper_pick(g, legs) if len(legs) > 1 else 0
                    g.legs.append(legs[pick])
                    if len(legs) > 1:
                        g.alternatives = [g.legs[:-1] + [leg] for k, leg in enumerate(legs) if k != pick]
                        g.closer_count = {}
                        g.branch_d = last.d_end
                    g.legs = g.legs[-8:]
                    todo.append(g)
                    continue
                share = math.log(len(legs))
                for leg in legs:
                    child = Hypothesis(g.legs[-7:] + [leg], g.state, g.log_w - share, last.d_end)
                    todo.append(child)
                    self.counters['hypotheses spawned'] += 1
        self.hyps = grown

    def _leg_after(self, last: PathLeg, track_id: str, direction: int) -> PathLeg:
        length = self.map.tracks[track_id].length_m
        return PathLeg(track_id, direction, 0.0 if direction > 0 else length, last.d_end, length)

    def _paper_pick(self, h: Hypothesis, legs: list[PathLeg]) -> int:
        """The branch nearest the latest fix (at the toe they are all close)."""
        if self._last_xy is None:
            return 0
        x, y = self._last_xy
        return int(np.argmin([self.map.project_on(leg.track_id, x, y).distance_m for leg in legs]))

    _last_xy: tuple[float, float] | None = None

    def _project_on_path(self, legs: list[PathLeg], d: float, x: float, y: float,
                         window: float = 60.0) -> tuple[float, Projection] | None:
        """The fix projected onto the legs of a path near d: (d_meas, projection)."""
        best = None
        for leg in legs:
            lo, hi = max(leg.d_start, d - window), min(leg.d_end, d + window)
            if lo > hi:
                continue
            s_a, s_b = leg.s_at(lo), leg.s_at(hi)
            proj = self.map.project_on(leg.track_id, x, y, min(s_a, s_b), max(s_a, s_b))
            if best is None or proj.distance_m < best[1].distance_m:
                best = (leg.d_start + leg.direction * (proj.s_m - leg.s_start), proj)
        return best

    def _gnss_update(self, x: float, y: float) -> None:
        self._last_xy = (x, y)
        cfg = self.config.filter
        top = max(self.hyps, key=lambda h: h.log_w)
        top_rejected = False
        eps = self.net.outlier_share
        for h in self.hyps:
            hit = self._project_on_path(h.legs, h.state.s, x, y)
            if hit is None:
                h.log_w += math.log(eps * 1e-3)
                continue
            d_meas, proj = hit
            d_meas += self.config.antenna_offset_m
            innov = d_meas - h.state.s
            S = h.state.P[0, 0] + cfg.var_s
            chi2 = innov * innov / S + proj.distance_m ** 2 / cfg.var_s
            gauss = math.exp(-0.5 * chi2) / (2.0 * math.pi * math.sqrt(S * cfg.var_s))
            # Robust weight: a multipath fix must not wipe out the right hypothesis.
            h.log_w += math.log((1.0 - eps) * gauss + eps * 1e-4)
            h.lateral_ema = 0.9 * h.lateral_ema + 0.1 * proj.lateral_m
            if chi2 > CHI2_2DOF:
                h.gnss_misses += 1
                if h is top:
                    top_rejected = True
                continue
            h.gnss_misses = 0
            h.state = kalman.update_scalar(h.state, kalman.S, d_meas, cfg.var_s)
            if self.net.branch_rule == 'paper':
                self._paper_check(h, x, y, proj.distance_m)
        if top_rejected:
            self.rejected['gnss: innovation beyond the chi-square gate'] += 1
            if top.gnss_misses >= self.net.relocalise_after:
                self.counters['relocalisations'] += 1
                self._initialise(top.state.t, {GNSS: (x, y)}, speed=top.state.v)

    def _paper_check(self, h: Hypothesis, x: float, y: float, distance: float) -> None:
        """Paper rule: several fixes in a row closer to another branch reset the filter there."""
        for k, alt in enumerate(h.alternatives):
            hit = self._project_on_path(alt[-1:], h.state.s, x, y)
            closer = hit is not None and hit[1].distance_m + 1e-9 < distance
            h.closer_count[k] = h.closer_count.get(k, 0) + 1 if closer else 0
            if h.closer_count[k] >= self.net.paper_reset_fixes:
                d_meas = hit[0] + self.config.antenna_offset_m
                old = h.legs
                h.legs = alt
                h.alternatives = [a for j, a in enumerate(h.alternatives) if j != k] + [old[-len(alt):]]
                h.closer_count = {}
                # "the KF is reset": P back to P0, s from the fix, speed kept
                h.state = kalman.initial_state(h.state.t, d_meas, h.state.v, h.state.a, self.config.filter)
                self.counters['branch resets (paper rule)'] += 1
                return

    def _scalar_update(self, index: int, z: float, var: float, sensor: str, gate: float) -> None:
        top = max(self.hyps, key=lambda h: h.log_w)
        for h in self.hyps:
            innov = z - h.state.x[index]
            S = h.state.P[index, index] + var
            if innov * innov / S > gate:
                if h is top:
                    self.rejected[f'{sensor}: innovation beyond the chi-square gate'] += 1
                continue
            h.state = kalman.update_scalar(h.state, index, z, var)

    def _normalise(self) -> None:
        # Merge hypotheses that have come onto the same place of the same track and
        # whose paths ahead agree (children of one switch share their place until the toe).
        merged: list[Hypothesis] = []
        keys: list[tuple[str, int, float, str]] = []
        for h in sorted(self.hyps, key=lambda h: -h.log_w):
            tid, s, direction = h.place(h.state.s)
            ahead = h.legs[-1].track_id
            twin = next((k for k, (t2, d2, s2, a2) in enumerate(keys)
                         if t2 == tid and d2 == direction and a2 == ahead and abs(s2 - s) < 2.0), None)
            if twin is not None:
                merged[twin].log_w = float(np.logaddexp(merged[twin].log_w, h.log_w))
            else:
                merged.append(h)
                keys.append((tid, direction, s, ahead))
        top = max(h.log_w for h in merged)
        total = top + math.log(sum(math.exp(h.log_w - top) for h in merged))
        floor = math.log(self.net.weight_floor)
        kept = [h for h in merged if h.log_w - total >= floor][: self.net.max_hypotheses]
        top = max(h.log_w for h in kept)
        total = top + math.log(sum(math.exp(h.log_w - top) for h in kept))
        for h in kept:
            h.log_w -= total
        self.hyps = kept

    # -- output ------------------------------------------------------------------

    @property
    def branch_probability(self) -> float:
        return math.exp(max(h.log_w for h in self.hyps)) if self.hyps else 0.0

    def estimate(self, t: float) -> Estimate | None:
        if not self.hyps:
            return None
        h = max(self.hyps, key=lambda h: h.log_w)
        st = kalman.predict(h.state, max(t, h.state.t), self.config.filter)
        track_id, s, direction = h.place(st.s)
        self.track_id = track_id
        share = self.branch_probability
        notes = [f'{len(self.hyps)} hypotheses, best {share:.2f}'] if share < self.net.resolved_share else []
        return self._estimate(st, track_id, s, direction, notes=notes, branch_probability=share,
                              hypotheses=len(self.hyps))


def make_estimator(track_map: TrackMap, config: EstimatorConfig, branch_rule: str,
                   network: NetworkConfig | None = None) -> TrackEstimator:
    """The single-track filter of the paper ('single_track') or the network estimator."""
    if branch_rule == 'single_track':
        return TrackEstimator(track_map, config)
    return NetworkEstimator(track_map, config, replace(network or NetworkConfig(), branch_rule=branch_rule))


__all__ = ['BRANCH_RULES', 'FilterConfig', 'NetworkConfig', 'NetworkEstimator', 'make_estimator']
