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
speed spike or a multipath jump of tens of metres is rejected and counted. A
sensor rejected for ``reexamine_after_s`` in a row while its readings agree
with each other is not locked out for good: the filter's uncertainty of that
state is widened until the reading can pass (an uncompensated grade, a
diverged filter).

GNSS errors are not white: a receiver's error stays much the same for tens of
seconds. So the cross-track offset of the fixes from each hypothesis' track
is judged against a slowly varying bias (first-order Gauss-Markov,
``gnss_tau_s``, carrying ``correlated_share`` of the fix variance plus the
map's own error; the share and the correlation time are learned from the fixes,
:mod:`rcas_estimator.receiver`), not as independent evidence per fix: a constant offset says
nothing about which leg is right; an offset that changes as the legs diverge
does. A fix reports its own covariance (RTK: centimetres), so good fixes
decide a branch within metres and poor ones do not decide it at all.

Where the IMU gives its yaw rate (``angular_velocity.z``), the heading it integrates
is weighed against each hypothesis' path every ``yaw_window_m`` of track: the legs
of a facing switch turn apart at once, while the fixes can tell them apart only when
they lie metres apart. The map's heading error (``map_heading_std_deg``, a polyline
for a curved track), the gyro's bias (learned standing, and per hypothesis while it
drives) and the place along a curve (as uncertain as s) make the variance; a gyro
that fits no path is not believed for a minute.

Where the network's running side is known (``running_side``: trams keep right, say),
each track of a double-track street is driven one way. Two such tracks lie 3.5-4 m
apart, and a receiver whose error leans one way for a minute fits the other as well as
its own; so a hypothesis driving a track against its way loses weight per metre driven
(``wrong_way_log_odds_per_m``), and one is born on the parallel track when the best one
does so. Fixes that can tell the tracks apart still decide: wrong-line working is seen.

Without GNSS the filter dead-reckons on the tachograph and IMU, its covariance
growing until the estimate is no longer valid; after ``max_dead_reckoning_s``
without a position fix it is dropped. Fixes that fit no hypothesis for
``relocalise_after_s`` (and agree with each other and with the tachograph)
start it again from GNSS, the direction taken from their motion. Speed and
acceleration are held within a tram's physical limits, s within its path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from rcas_common.track_map import Projection, TrackMap
from rcas_estimator import kalman
from rcas_estimator.estimator import (ACCEL, GNSS, SPEED, YAW, Estimate, EstimatorConfig, EstimatorError, Fix, Place,
                                      TrackEstimator, log_normal_cdf, unknown_track_message, widened)
from rcas_estimator.kalman import FilterConfig, FilterState
from rcas_estimator.receiver import ReceiverModel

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
    bias: float = 0.0         # GNSS cross-track bias, left of the driving direction, m
    bias_var: float = -1.0    # its variance (< 0: not started)
    bias_t: float = -math.inf
    bias_model_var: float = -1.0  # the along-track bias' stationary variance it was last predicted with (< 0: none)
    gate_runs: dict[str, list[tuple[float, float]]] = field(default_factory=dict)  # sensor: (t, z) rejected in a row
    # the gyro's heading less its path's: [offset, bias (rad/s)], covariance (cc, cb, bb), and when
    # last judged (nan: not started, a new-born or after a gap in the readings)
    yaw_x: tuple[float, float] = (0.0, 0.0)
    yaw_P: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_t: float = math.nan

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
    relocalise_after: int = 5        # fixes that fit no hypothesis, in a row and consistent, ...
    relocalise_after_s: float = 2.0  # ... over this long, before starting again from GNSS
    gnss_tau_s: float = 30.0         # correlation time of the GNSS error along the track (the filter's bias state)
    cross_track_tau_s: float = 30.0  # ... and across it, for the branch evidence
    correlated_share: float = 0.0    # prior share of a fix's variance that is that slow bias (receivers: most) ...
    learn_correlation: bool = True   # ... learned from the fixes' variogram (False: the prior only)
    learn_tau: bool = True           # the two correlation times learned from it too (False: as configured)
    along_track_bias: bool = True    # the filter carries that slow error along the track as a state
    map_std_m: float = 0.3           # the map centreline's own (slowly varying) error
    reexamine_after_s: float = 3.0   # a sensor gated out this long in a row (self-consistent) widens P
    birth_every: int = 10            # steps between looks for nearby tracks no hypothesis is on
    birth_radius_m: float = 10.0     # ... that close to the best estimate
    birth_share: float = 1e-3        # the prior share a new-born hypothesis starts with
    birth_offset_m: float = 1.5      # ... when the fixes have drifted this far to one side
    # With a running side (EstimatorConfig.running_side): a hypothesis driving a track of a
    # double-track street against the way it is run loses this much log-weight per metre:
    # 10 times less likely per 30 m than one on the parallel track driving it the right way.
    wrong_way_log_odds_per_m: float = math.log(10.0) / 30.0
    wrong_way_birth_log_odds: float = math.log(100.0)   # ... and one born so starts 100 times less likely
    # The IMU's yaw rate, where its driver gives it: the heading it integrates over each
    # window of track driven against each hypothesis' path (the map's heading change there).
    yaw_window_m: float = 10.0          # a heading point judged every this much track driven
    map_heading_std_deg: float = 3.0    # the map's heading at a point (a polyline for a smooth track)
    heading_chord_m: float = 5.0        # half the distance between the bogie pivots: the body's heading is that chord's
    gyro_std_dps: float = 0.1           # a reading's noise where the driver gives no covariance
    gyro_bias_std_dps: float = 1.0      # an uncalibrated gyro's bias at the start (learned standing and driving)
    yaw_max_log_odds: float = 8.0       # at most this much weight lost per point (a bad map vertex)

    def __post_init__(self) -> None:
        if self.branch_rule not in BRANCH_RULES:
            raise ValueError(f'branch_rule must be one of {BRANCH_RULES}, got {self.branch_rule!r}')
        if not 0.0 <= self.correlated_share < 1.0:
            raise ValueError(f'correlated_share must be in [0, 1), got {self.correlated_share!r}')


BIRTH_VAR_S_M2 = 1.0   # where two tracks' places along them may differ (their geometry)
YAW_GAP_S = 0.5        # yaw-rate readings further apart are not integrated across
GYRO_BIAS_WALK_RPS = math.radians(0.01)   # how fast a gyro's bias wanders, per sqrt(s)
GYRO_STILL_TAU_S = 5.0  # the standing gyro's bias is averaged over about this long
YAW_MISFITS = 5        # heading points in a row beyond 3 sigma of every path: the gyro is not believed ...
YAW_DISTRUST_S = 60.0  # ... for this long


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class NetworkEstimator(TrackEstimator):
    """Sensor checks of :class:`TrackEstimator`, fusion on the track graph."""

    def __init__(self, track_map: TrackMap, config: EstimatorConfig,
                 network: NetworkConfig = NetworkConfig()) -> None:
        if config.track_id and config.track_id not in track_map.tracks:
            raise EstimatorError(unknown_track_message(track_map, config.track_id))
        super().__init__(track_map, replace(config, track_id=''))
        self.net = network
        self.hyps: list[Hypothesis] = []
        self._receiver = self._new_receiver()
        self.known_direction = config.direction if config.track_id else 0
        self.start_track = config.track_id
        self.counters.update({'branch resets (paper rule)': 0, 'relocalisations': 0, 'hypotheses spawned': 0})  # shown from 0
        self._unfit: list[tuple[float, Fix]] = []       # fixes no hypothesis took, in a row
        self._speeds: list[tuple[float, float]] = []    # recent tachograph readings (t, v)
        # the way each track of a double-track street is driven (none: no running side given)
        self._one_way = track_map.running_directions(config.running_side) if config.running_side else {}

    # -- inputs ------------------------------------------------------------------

    def _gnss_value(self, fix: Fix) -> Fix | str:
        if not self.map.within_distance(fix.x, fix.y, self.config.max_offtrack_m):
            self.nearest_rejected_m = self.map.project_xy(fix.x, fix.y).distance_m
            return f'fix more than {self.config.max_offtrack_m:.0f} m off every track'
        return fix

    def _tracking(self) -> bool:
        return bool(self.hyps)

    def _lose(self, reason: str) -> None:
        self.hyps = []
        self._unfit = []
        self.lost_reason = reason

    def _filter_time(self) -> float:
        return self.hyps[0].state.t if self.hyps else -math.inf

    # -- fusion ------------------------------------------------------------------

    def _step(self, t: float, values: dict[str, object]) -> int:
        cfg = self.config.filter
        if SPEED in values:
            self._speeds = [(ts, v) for ts, v in self._speeds if ts > t - 10.0] + [(t, float(values[SPEED]))]
        if not self.hyps:
            if GNSS not in values:
                return 0
            if self._started and self._tacho_speed(t) is not None:
                # dead reckoning ended: start again only from fixes that move with the wheels
                # (not from the inertial drift that a tunnel's receiver may still report)
                self._unfitting(t, values[GNSS])
            else:
                self._initialise(t, values[GNSS])
            return 1
        tau_b, var_b = self._tau_along, self._bias_var()
        for h in self.hyps:
            d0 = h.state.s
            var_h = self._bias_model(h, var_b)   # may widen h.state's P[b, b] first
            h.state = self._braked_to_a_stand(h.state, kalman.predict_biased(h.state, t, cfg, tau_b, var_h))
            if self._one_way and self._wrong_way(h):
                # evidence per metre driven, not per fix: standing still says nothing
                h.log_w -= self.net.wrong_way_log_odds_per_m * abs(h.state.s - d0)
        self._extend_paths()
        if SPEED in values:
            self._scalar_update(t, kalman.V, float(values[SPEED]), self._tacho_var(float(values[SPEED])),
                                SPEED, CHI2_1DOF_SPEED)
        if ACCEL in values:
            self._scalar_update(t, kalman.A, values[ACCEL], cfg.var_a, ACCEL, CHI2_1DOF)
        if YAW in values:
            self._yaw_update(t, values[YAW])
        if GNSS in values:
            self._gnss_update(t, values[GNSS])
        if not self.hyps:
            return 1  # relocalisation found no track near the fixes
        for h in self.hyps:
            h.log_w += self._bound_evidence(h.state)
            h.state = self._bounded(h.state)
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
        if abs(top.lateral_ema) < self.net.birth_offset_m and not (self._one_way and self._wrong_way(top)):
            return  # the fixes centre on our track, driven the way it is run: no reason to look for another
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
            # Born as sure of its place along the track as the hypothesis it is born beside
            # (plus the two tracks' own difference): a new-born given a wide position would
            # be judged fresh against a hypothesis whose position carries a drift's error,
            # and win on that alone.
            P = top.state.P.copy()
            P[kalman.S, kalman.S] += BIRTH_VAR_S_M2
            self.hyps.append(Hypothesis([leg], FilterState(top.state.t, top.state.x, P),
                                        top.log_w + math.log(self.net.birth_share)
                                        + self._way_prior(proj.track_id, d_dir)))
            self.counters['hypotheses spawned'] += 1

    def _way_prior(self, track_id: str, direction: int) -> float:
        """The log-weight a hypothesis starts with for the way it drives its track: less by
        ``wrong_way_birth_log_odds`` against the way a one-way track is run, whether born or
        relocalised there (a tram standing at a stop gains no per-metre evidence, and a city
        start is often a standing one)."""
        return -self.net.wrong_way_birth_log_odds if self._against(track_id, direction) else 0.0

    def _against(self, track_id: str, direction: int) -> bool:
        """Whether driving track_id in direction is against the way that track is run."""
        return self._one_way.get(track_id, direction) != direction

    def _wrong_way(self, h: Hypothesis) -> bool:
        """Whether h drives a one-way track of a double-track street against its way."""
        tid, _, direction = h.place(h.state.s)
        return self._against(tid, direction)

    def _initialise(self, t: float, fix: Fix, recent: list[tuple[float, Fix]] = ()) -> None:
        """Hypotheses on every track near the fix, in each direction the motion allows.

        Args:
            t: Time of the fix.
            fix: The fix to start from.
            recent: Earlier fixes of the same run (relocalisation): their motion along
                a candidate track gives its driving direction and speed. A diverged
                state never does (it may have run backwards).
        """
        cfg = self.config.filter
        x, y = fix.x, fix.y
        first = not self._started
        self._started = True
        if self.start_track and first:
            candidates = [self.map.project_xy(x, y, [self.start_track])]
        elif self.net.branch_rule == 'paper':
            candidates = [self.map.project_xy(x, y)]  # the paper: the nearest track
        else:
            candidates = self.map.nearby(x, y, self.net.init_radius_m) or [self.map.project_xy(x, y)]
        tacho = self._tacho_speed(t)
        self.hyps = []
        for proj in candidates:
            var_fix = max(fix.variance_along(proj.ux, proj.uy, cfg.var_s), self.config.min_fix_std_m ** 2)
            motion = self._motion_along(proj.track_id, list(recent) + [(t, fix)], var_fix)
            if motion is not None and not (self.start_track and first):
                directions, v0 = (motion[0],), tacho if tacho is not None else motion[1]
            else:
                directions = (self.known_direction,) if self.known_direction else (1, -1)
                v0 = tacho if tacho is not None else (motion[1] if motion else 0.0)
            # Without a tachograph the speed is unknown: admit any a tram can drive
            # (P0 = 1 (m/s)^2 would gate out the fixes of a tram already at 25 m/s).
            var_v = cfg.p0[kalman.V] if tacho is not None else (0.5 * self.config.max_speed_mps) ** 2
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
                state = kalman.initial_state(t, 0.0, v0, 0.0, cfg)
                # P0 = I (Table I) claims a 1 m position from a 5 m fix: on a network
                # that overconfidence lets a wrong track or direction win before the
                # first fixes have been averaged. Start s with the fix's own variance.
                P = state.P.copy()
                P[kalman.S, kalman.S] = max(P[kalman.S, kalman.S], var_fix) if fix.cov is None else var_fix
                P[kalman.V, kalman.V] = var_v
                # (relocalised from a wrong leg onto a double-track street without it, city
                # seed 25's tram took the parallel track the wrong way on half a second of
                # fixes leaning 3.9 m towards it, and judged its follower's track empty for 20 s)
                self.hyps.append(Hypothesis([leg], kalman.with_bias(FilterState(t, state.x, P), self._bias_var()),
                                            self._way_prior(proj.track_id, direction)))
        self._last_fix_t = t
        self.lost_reason = ''
        self._unfit = []
        # What the fixes' errors were like before (an inertial drift, say) is learned again,
        # from the slow share learned so far: the receiver is the same, and restarted as
        # white its fixes weighed 3.9 m to the wrong parallel track as 7 independent ones
        # in 0.7 s (city seed 25: 4.6 log-units of running-side prior overturned)
        self._receiver = self._new_receiver(max(self._receiver.share, self.net.correlated_share))
        self._normalise()

    _started = False

    def _bound_evidence(self, st: FilterState) -> float:
        """log P(the speed is within a tram's bounds | this hypothesis' filter): a
        hypothesis whose filter wants to run backwards faster than a tram reverses is
        driving the wrong way (without a tachograph only this tells the directions apart)."""
        sd = math.sqrt(max(st.P[kalman.V, kalman.V], 1e-9))
        lo = -self.config.speed_margin_mps
        hi = self.config.max_speed_mps + self.config.speed_margin_mps
        z = min(st.v - lo, hi - st.v) / sd
        return 0.0 if z >= 0.0 else log_normal_cdf(z)

    def _tacho_speed(self, t: float) -> float | None:
        """The mean tachograph reading of the last 2 s, or None without one."""
        recent = [v for ts, v in self._speeds if ts > t - 2.0]
        return float(np.mean(recent)) if recent else None

    def _motion_along(self, track_id: str, fixes: list[tuple[float, Fix]],
                      var_fix: float) -> tuple[int, float] | None:
        """(direction, speed) of a run of fixes along a track, from a straight-line fit of
        their track positions over time; None when they do not show a clear motion."""
        if len(fixes) < 3 or fixes[-1][0] - fixes[0][0] < 1.0:
            return None
        # The slope's standard error: from the scatter, never below what the fixes'
        # own variance allows (a run of fixes may scatter less than they claim).
        slope, se = self._track_slope(track_id, fixes, 0.25 * var_fix)
        if abs(slope) < max(0.5, 3.0 * se):
            return None
        return (1 if slope > 0.0 else -1), min(abs(slope), self.config.max_speed_mps)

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
                    if g.state.s > last.d_end:
                        # a dead end (buffer stop): the tram cannot be beyond it, and a
                        # hypothesis that puts it there is weighed by how far
                        g.log_w += log_normal_cdf(
                            (last.d_end - g.state.s) / math.sqrt(max(g.state.P[kalman.S, kalman.S], 1e-9)))
                        x = g.state.x.copy()
                        x[kalman.S], x[kalman.V], x[kalman.A] = last.d_end, min(x[kalman.V], 0.0), min(x[kalman.A], 0.0)
                        g.state = FilterState(g.state.t, x, widened(g.state, x))
                        self.counters['state bounded (end of track)'] += 1
                    grown.append(g)  # the path stops here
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
                    child = replace(g, legs=g.legs[-7:] + [leg], log_w=g.log_w - share, branch_d=last.d_end,
                                    alternatives=[], closer_count={},
                                    gate_runs={k: list(v) for k, v in g.gate_runs.items()})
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
                         window: float = 60.0) -> tuple[float, Projection, PathLeg] | None:
        """The fix projected onto the legs of a path near d: (d_meas, projection, leg)."""
        best = None
        for leg in legs:
            lo, hi = max(leg.d_start, d - window), min(leg.d_end, d + window)
            if lo > hi:
                continue
            s_a, s_b = leg.s_at(lo), leg.s_at(hi)
            proj = self.map.project_on(leg.track_id, x, y, min(s_a, s_b), max(s_a, s_b))
            if best is None or proj.distance_m < best[1].distance_m:
                best = (leg.d_start + leg.direction * (proj.s_m - leg.s_start), proj, leg)
        return best

    def _gnss_update(self, t: float, fix: Fix) -> None:
        self._last_xy = (fix.x, fix.y)
        var = fix.mean_variance(self.config.filter.var_s)
        prev = self._last_fix_var
        # the receiver's variance for the bias model: up at once (a receiver leaving RTK),
        # down over ~10 s, so a covariance that jitters from fix to fix does not make the
        # bias look freshly unknown at every fix
        self._last_fix_var = var if prev is None or var >= prev else \
            var + (prev - var) * math.exp(-max(t - self._last_fix_var_t, 0.0) / 10.0)
        self._last_fix_var_t = t
        cfg = self.config.filter
        share = self._receiver.share   # one model of this receiver for every hypothesis of this fix
        floor = self.config.min_fix_std_m ** 2
        top = max(self.hyps, key=lambda h: h.log_w)
        top_rejected = False
        taken = False
        top_hit = None
        eps = self.net.outlier_share
        for h in self.hyps:
            hit = self._project_on_path(h.legs, h.state.s, fix.x, fix.y)
            if h is top:
                top_hit = hit
            if hit is None:
                # far from anywhere on its path (a run-away state): a miss like any other
                h.log_w += math.log(eps * 1e-3)
                h.gnss_misses += 1
                top_rejected = top_rejected or h is top
                continue
            d_meas, proj, leg = hit
            d_meas += self.config.antenna_offset_m
            ux, uy = proj.ux, proj.uy
            var_along = max(fix.variance_along(ux, uy, cfg.var_s), floor)
            var_cross = max(fix.variance_along(-uy, ux, cfg.var_s), floor)
            var_white = max((1.0 - share) * var_along, floor)
            innov, S = kalman.fix_innovation(h.state, d_meas, var_white)
            # Is the fix on this path at all (the gate), and how likely is its offset
            # given the slowly varying error of the fixes so far (the weight)?
            chi2_gate = innov * innov / S + proj.distance_m ** 2 / (var_cross + self.net.map_std_m ** 2)
            r2, S_lat = self._lateral(h, t, proj.lateral_m * leg.direction, var_cross, share)
            gauss = math.exp(-0.5 * (innov * innov / S + r2)) / (2.0 * math.pi * math.sqrt(S * S_lat))
            # Robust weight: a multipath fix must not wipe out the right hypothesis.
            h.log_w += math.log((1.0 - eps) * gauss + eps * 1e-4)
            h.lateral_ema = 0.9 * h.lateral_ema + 0.1 * proj.lateral_m
            if chi2_gate > CHI2_2DOF:
                h.gnss_misses += 1
                if h is top:
                    top_rejected = True
                continue
            h.gnss_misses = 0
            taken = True
            h.state = kalman.update_fix(h.state, d_meas, var_white)
            if self.net.branch_rule == 'paper':
                self._paper_check(h, fix.x, fix.y, proj.distance_m)
        if taken:
            self._last_fix_t = t
            self._unfit = []
            self._learn_correlation(t, fix, top_hit)
        else:
            self._unfitting(t, fix)
        if top_rejected:
            self.rejected['gnss: innovation beyond the chi-square gate'] += 1

    # -- the gyro's heading --------------------------------------------------------

    _yaw_t: float = math.nan       # the last yaw-rate reading's time ...
    _yaw_rate: float = 0.0         # ... and value
    _psi: float = 0.0              # heading integrated from the readings, rad (0: where they began)
    _psi_var: float = 0.0          # ... its variance from the readings' noise since the last point
    _yaw_s: float = math.nan       # the best hypothesis' s at the last point judged
    _yaw_misfits = 0               # points in a row that fit no hypothesis' path (beyond 3 sigma)
    _gyro_still = 0.0              # the yaw rate read while standing: the gyro's bias, rad/s
    _yaw_distrust_until = -math.inf

    def _yaw_update(self, t: float, value: tuple[float, float | None]) -> None:
        """Integrate the yaw rate; every ``yaw_window_m`` of track driven, weigh each
        hypothesis by how well its path's heading there fits the gyro's.

        The gyro's heading differs from a path's by an offset (where the integration
        began) that drifts with the gyro's bias: each hypothesis carries it as a
        two-state filter [offset, bias] on the residual heading, inherited by its
        branches at a switch. A diverging leg turns away from the other, by 8-20
        degrees within metres of the toe or gently over 50 m, where the legs lie too
        close for GNSS to tell; its residual departs from the offset the common track
        before the toe established, and each point's innovation is evidence once (the
        map's heading error at points a window apart taken as independent; the
        gyro's error is its own, not shared with the fixes).
        """
        rate, var = value
        net = self.net
        var = var if var is not None else math.radians(net.gyro_std_dps) ** 2
        # Standing (two tachograph readings of 0 in a row), the gyro reads its own bias:
        # learned over ~GYRO_STILL_TAU_S and taken off every reading (a real MEMS gyro
        # read -0.81 deg/s at a station: ETH-PBL's Modena recording).
        if len(self._speeds) >= 2 and self._speeds[-1][1] == 0.0 == self._speeds[-2][1] \
                and t - self._speeds[-1][0] < 1.0 and math.isfinite(self._yaw_t):
            k = min(max(t - self._yaw_t, 0.0) / GYRO_STILL_TAU_S, 1.0)
            self._gyro_still += k * (rate - self._gyro_still)
        rate -= self._gyro_still
        if not math.isfinite(self._yaw_t) or t - self._yaw_t > YAW_GAP_S:
            # (again) from here: no hypothesis' offset holds across a gap
            self._yaw_t, self._yaw_rate, self._psi, self._psi_var, self._yaw_s = t, rate, 0.0, 0.0, math.nan
            for h in self.hyps:
                h.yaw_t = math.nan
            return
        dt = t - self._yaw_t
        self._psi += 0.5 * (rate + self._yaw_rate) * dt
        self._psi_var += var * dt * dt
        self._yaw_t, self._yaw_rate = t, rate
        top = max(self.hyps, key=lambda h: h.log_w)
        if math.isfinite(self._yaw_s) and abs(top.state.s - self._yaw_s) < net.yaw_window_m:
            return
        self._yaw_s = top.state.s
        var_map = math.radians(net.map_heading_std_deg) ** 2
        var_bias = math.radians(net.gyro_bias_std_dps) ** 2
        # a gyro that fits no path for YAW_MISFITS points in a row is not believed for
        # YAW_DISTRUST_S (a driver reporting zeros as rates, a gyro mounted turned): its
        # points still run, its weights are not applied
        trusted = t >= self._yaw_distrust_until
        fits = [f for f in (self._heading_point(h, t, var_map, var_bias, trusted) for h in self.hyps)
                if f is not None]
        self._psi_var = 0.0
        if not fits:
            return
        best_fit = min(fits)
        self.counters['gyro heading points judged'] += 1
        self._yaw_misfits = self._yaw_misfits + 1 if best_fit > 9.0 else 0
        if self._yaw_misfits >= YAW_MISFITS and trusted:
            self._yaw_distrust_until = t + YAW_DISTRUST_S
            self._yaw_misfits = 0
            self.counters['gyro not believed (fits no path)'] += 1

    def _heading_point(self, h: Hypothesis, t: float, var_map: float, var_bias: float,
                       trusted: bool) -> float | None:
        """One heading point of h: its [offset, bias] filter updated, its weight too when
        the gyro is ``trusted``; the squared normalised innovation (None: h's first point)."""
        d = h.state.s
        z = self._psi - self._path_heading(h, d)    # gyro less map: offset + bias * t + errors
        if not math.isfinite(h.yaw_t):
            h.yaw_x, h.yaw_P, h.yaw_t = (z, 0.0), (var_map, 0.0, var_bias), t
            return None
        # predict: the offset drifts with the bias; the bias wanders slowly
        tau = t - h.yaw_t
        c, b = h.yaw_x
        pcc, pcb, pbb = h.yaw_P
        c += b * tau
        pcc, pcb = pcc + 2.0 * tau * pcb + tau * tau * pbb + self._psi_var, pcb + tau * pbb
        pbb += (GYRO_BIAS_WALK_RPS * GYRO_BIAS_WALK_RPS) * tau
        # in a curve, where along it the point lies is as uncertain as s
        bend = _wrap(self._path_heading(h, d + 1.0) - self._path_heading(h, d - 1.0)) / 2.0
        S = pcc + var_map + bend * bend * float(h.state.P[kalman.S, kalman.S])
        y = _wrap(z - c)
        if trusted:
            # the likelihood, not just the residual: a hypothesis whose offset is less
            # known (born since) must not gain by explaining the same turn loosely
            h.log_w += max(-0.5 * (y * y / S + math.log(S / var_map)), -self.net.yaw_max_log_odds)
        kc, kb = pcc / S, pcb / S
        h.yaw_x = (c + kc * y, b + kb * y)
        h.yaw_P = ((1.0 - kc) * pcc, (1.0 - kc) * pcb, pbb - kb * pcb)
        h.yaw_t = t
        return y * y / S

    def _path_heading(self, h: Hypothesis, d: float) -> float:
        """The heading of a tram body at path distance d on h's path, in the driving
        direction: the chord between its bogies (``heading_chord_m`` either side), which
        also smooths a polyline's kinks as a real track's curve does."""
        x0, y0 = self._path_xy(h, d - self.net.heading_chord_m)
        x1, y1 = self._path_xy(h, d + self.net.heading_chord_m)
        return math.atan2(y1 - y0, x1 - x0)

    def _path_xy(self, h: Hypothesis, d: float) -> tuple[float, float]:
        tid, s, _ = h.place(d)
        x, y, _ = self.map.xy_at(tid, s)
        return x, y

    def _lateral(self, h: Hypothesis, t: float, offset: float, var_cross: float,
                 share: float) -> tuple[float, float]:
        """The fix's cross-track offset (left of the driving direction) against the
        hypothesis' GNSS bias: (squared normalised residual, its variance); updates the bias.

        The bias is a first-order Gauss-Markov process: it keeps most of its value
        from fix to fix, so a constant offset is absorbed after the first fixes,
        while an offset that grows (a leg diverging from where the fixes are) is not.
        """
        corr = share * var_cross + self.net.map_std_m ** 2
        white = max((1.0 - share) * var_cross, self.config.min_fix_std_m ** 2)
        if h.bias_var < 0.0:
            b, Pb = 0.0, corr
        else:
            phi = math.exp(-max(t - h.bias_t, 0.0) / self._tau_cross)
            b, Pb = phi * h.bias, phi * phi * h.bias_var + (1.0 - phi * phi) * corr
            # held within what the bias model now allows: once the fixes have shown
            # themselves white, an offset absorbed at the start is no longer excused
            lim = 3.0 * math.sqrt(corr)
            b, Pb = min(max(b, -lim), lim), min(Pb, corr)
        S = Pb + white
        r = offset - b
        K = Pb / S
        h.bias, h.bias_var, h.bias_t = b + K * r, (1.0 - K) * Pb, t
        return r * r / S, S

    def _new_receiver(self, prior_share: float | None = None) -> ReceiverModel:
        """A receiver model with nothing learned yet, its slow share ``prior_share``
        (default the configured ``correlated_share``)."""
        share = self.net.correlated_share if prior_share is None else prior_share
        return ReceiverModel(share, self.net.learn_correlation, self.net.learn_tau)

    @staticmethod
    def _bias_model(h: Hypothesis, var_b: float) -> float:
        """var_b for h's prediction, h's state first brought to it (:func:`kalman.rebiased`:
        the share learned from the fixes, a receiver leaving RTK)."""
        ref, h.bias_model_var = h.bias_model_var, var_b
        if ref >= 0.0 and h.state.P.shape[0] > kalman.B:
            h.state = kalman.rebiased(h.state, ref, var_b)
        return var_b

    def _bias_var(self) -> float:
        """Stationary variance of the fixes' slow error along the track: the learned share of
        a typical fix's variance (the last one's, else var_s) plus the map's own error."""
        if not self.net.along_track_bias:
            return 0.0
        var = self._last_fix_var if self._last_fix_var is not None else self.config.filter.var_s
        return self._receiver.share * var + self.net.map_std_m ** 2

    _last_fix_var: float | None = None
    _last_fix_var_t = -math.inf
    def _learn_correlation(self, t: float, fix: Fix, hit: tuple[float, Projection, PathLeg] | None) -> None:
        """The best hypothesis' cross-track offset of a taken fix, and its variance, to the
        receiver model (:mod:`rcas_estimator.receiver`)."""
        if hit is None:
            return
        proj = hit[1]
        var = max(fix.variance_along(-proj.uy, proj.ux, self.config.filter.var_s), self.config.min_fix_std_m ** 2)
        self._receiver.add(t, proj.lateral_m * hit[2].direction, var)

    @property
    def _tau_along(self) -> float:
        tau = self._receiver.tau_s
        return self.net.gnss_tau_s if tau is None else tau

    @property
    def _tau_cross(self) -> float:
        tau = self._receiver.tau_s
        return self.net.cross_track_tau_s if tau is None else tau

    def _track_slope(self, track_id: str, fixes: list[tuple[float, Fix]],
                     min_scatter_var: float = 0.0) -> tuple[float, float]:
        """Speed along a track of a run of fixes, from a straight-line fit of their track
        positions over time, and its standard error (from the fit's scatter, at least
        min_scatter_var per fix)."""
        ts = np.array([t for t, _ in fixes])
        ss = np.array([self.map.project_on(track_id, f.x, f.y).s_m for _, f in fixes])
        tc = ts - ts.mean()
        slope = float(tc @ (ss - ss.mean()) / (tc @ tc))
        resid = ss - ss.mean() - slope * tc
        scatter = max(float(resid @ resid) / max(len(ss) - 2, 1), min_scatter_var)
        return slope, math.sqrt(scatter / float(tc @ tc))

    def _moves_like_the_wheels(self, t: float, fix: Fix) -> bool:
        """Do the unfit fixes move along their track at the tachograph's speed? An inertial
        position that a receiver reports as a fix in a tunnel drifts smoothly away (its speed
        error grows by about 0.01 m/s every second); real fixes scatter, or move with the
        tram. The slope of a straight-line fit is compared with the wheels within three of
        its standard errors (from the fit's own scatter) and 0.5 m/s."""
        tacho = self._tacho_speed(t)
        if tacho is None:
            return True   # nothing to compare with
        slope, se = self._track_slope(self.map.project_xy(fix.x, fix.y).track_id, self._unfit)
        n_tacho = max(sum(1 for ts_, _ in self._speeds if ts_ > t - 2.0), 1)
        tolerance = max(0.5, 3.0 * se + 3.0 * math.sqrt(self.config.filter.var_v / n_tacho))
        return abs(abs(slope) - tacho) <= tolerance

    def _unfitting(self, t: float, fix: Fix) -> None:
        """A fix no hypothesis took. A run of them that agree with each other (and with
        the tachograph) for relocalise_after_s starts the estimate again from GNSS:
        whatever happened before, consistent fixes are not ignored for long."""
        if self._unfit:
            t0, prev = self._unfit[-1]
            var = 2.0 * (prev.mean_variance(self.config.filter.var_s) + fix.mean_variance(self.config.filter.var_s))
            reach = (self.config.max_speed_mps + self.config.speed_margin_mps) * (t - t0) + 4.0 * math.sqrt(var)
            if math.hypot(fix.x - prev.x, fix.y - prev.y) > reach:
                self._unfit = []  # a jump: the run starts again here
        self._unfit.append((t, fix))
        # with no estimate left (dead reckoning ended) there is nothing to protect from a
        # multipath jump: a second of fixes that move with the wheels is enough
        wait_s = self.net.relocalise_after_s if self.hyps else 0.5 * self.net.relocalise_after_s
        if len(self._unfit) < self.net.relocalise_after or t - self._unfit[0][0] < wait_s:
            return
        if not self._moves_like_the_wheels(t, fix):
            self.rejected['gnss: unfit fixes move unlike the tachograph (not relocalised)'] += 1
            self._unfit = self._unfit[1:]
            return
        self.counters['relocalisations'] += 1
        run, self._unfit = self._unfit, []
        self._initialise(t, fix, run[:-1])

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
                h.state = kalman.with_bias(kalman.initial_state(h.state.t, d_meas, h.state.v, h.state.a,
                                                                self.config.filter), self._bias_var())
                self.counters['branch resets (paper rule)'] += 1
                return

    def _scalar_update(self, t: float, index: int, z: object, var: float, sensor: str, gate: float) -> None:
        top = max(self.hyps, key=lambda h: h.log_w)
        for h in self.hyps:
            value = float(z) if sensor != ACCEL else self._own_accel(z, *h.place(h.state.s))
            innov = value - h.state.x[index]
            S = h.state.P[index, index] + var
            if innov * innov / S > gate:
                if h is top:
                    self.rejected[f'{sensor}: innovation beyond the chi-square gate'] += 1
                self._gated_out(h, t, index, value, var, sensor)
                continue
            h.gate_runs.pop(sensor, None)
            h.state = kalman.update_scalar(h.state, index, value, var)

    def _gated_out(self, h: Hypothesis, t: float, index: int, z: float, var: float, sensor: str) -> None:
        """A sensor must not stay locked out by the gate while it agrees with itself: after
        reexamine_after_s of rejections in a row whose readings are mutually consistent,
        the filter's own uncertainty of that state is what is wrong, and it is widened."""
        run = h.gate_runs.setdefault(sensor, [])
        if run:
            t0, z0 = run[-1]
            if abs(z - z0) > 4.0 * math.sqrt(2.0 * var) + self.config.max_tram_accel_mps2 * (t - t0):
                run.clear()  # readings that disagree with each other: noise or a fault
        run.append((t, z))
        if t - run[0][0] < self.net.reexamine_after_s:
            return
        P = h.state.P.copy()
        P[index, index] += (z - h.state.x[index]) ** 2
        h.state = FilterState(h.state.t, h.state.x, P)
        run.clear()
        self.counters[f'gate re-examined: {sensor}'] += 1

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

    def places(self, t: float, within_m: float = 5.0) -> list[Place]:
        """Where the hypotheses put the tram at t: first the best hypothesis' place, then the
        others most probable first. Hypotheses on the same track and direction with s within
        a few metres are one place (before a facing switch the legs' hypotheses share the
        approach track, and the tram's place is not in doubt there)."""
        out: list[list] = []
        for h in sorted(self.hyps, key=lambda h: -h.log_w):
            # each hypothesis' position at t from its own filter (updated with the same fixes)
            tid, s, d = h.place(h.state.s + h.state.v * max(t - h.state.t, 0.0))
            w = math.exp(h.log_w)
            for p in out:
                if p[0] == tid and p[2] == d and abs(p[1] - s) < within_m:
                    p[3] += w
                    break
            else:
                out.append([tid, s, d, w])
        found = [Place(tid, s, d, min(w, 1.0)) for tid, s, d, w in out]   # [0]: the best hypothesis'
        return found[:1] + sorted(found[1:], key=lambda p: -p.probability)

    def estimate(self, t: float) -> Estimate | None:
        if not self.hyps:
            return None
        h = max(self.hyps, key=lambda h: h.log_w)
        st = kalman.predict_biased(h.state, max(t, h.state.t), self.config.filter, self._tau_along,
                                   self._bias_var())
        st = FilterState(st.t, st.x[:3], st.P[:3, :3])   # the published [s, v, a]
        track_id, s, direction = h.place(st.s)
        self.track_id = track_id
        here, *others = self.places(st.t)
        share = here.probability
        notes = [f'{len(self.hyps)} hypotheses, best {share:.2f}'] if share < self.net.resolved_share else []
        return self._estimate(st, track_id, s, direction, notes=notes, branch_probability=share,
                              hypotheses=len(self.hyps), alternatives=tuple(others))


def make_estimator(track_map: TrackMap, config: EstimatorConfig, branch_rule: str,
                   network: NetworkConfig | None = None) -> TrackEstimator:
    """The single-track filter of the paper ('single_track') or the network estimator."""
    if branch_rule == 'single_track':
        return TrackEstimator(track_map, config)
    return NetworkEstimator(track_map, config, replace(network or NetworkConfig(), branch_rule=branch_rule))


__all__ = ['BRANCH_RULES', 'FilterConfig', 'NetworkConfig', 'NetworkEstimator', 'make_estimator']
