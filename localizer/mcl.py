"""The thesis's Monte Carlo localizer (§6.2.3): similarity of simulated and real sonar readings, roulette
resampling, relocalization, dispersion and the distance filter. Plain arrays in and out.

Similarity (how the distance W_p becomes a number in [0, 1]): with U_p the sensors particle p uses
(all finite real readings, minus those its distance filter drops),

    W_p   = sqrt( Σ_{s∈U_p} (SR_s − SS_ps)² )                       (the thesis's formula)
    W_max = sqrt( Σ_{s∈U_p} (max_m_s − min_m_s)² )                  (the largest W the sensors allow)
    sim_p = 1 − W_p / W_max                                         (1: identical, 0: as far as possible)

A particle off the enclosed map area, or with no usable sensor, gets similarity 0. The estimate is
the most similar particle and its probability is its similarity.

The filter has two modes. Searching (a uniform or region start, and after every relocalization) is
the thesis as written. Tracking (from the cycle the localized rule holds, and from a known start)
departs from it in two places, both measured on the Trinity tour and the dynamic levels:

* Resampling draws in proportion to sim_p ** selection_power instead of sim_p. With the literal
  weights a tracking cloud's particles differ by a few per cent (at the true pose sim is about 0.92,
  a few centimetres off about 0.88: the sonars' random rays alone leave ~8 cm of mismatch per sensor),
  so particles a few centimetres off survive for tens of cycles and one of them is often the best of
  its cycle (jumps of 5-8 cm). sim ** k ≈ exp(−k · W_p / W_max) makes the similarity a likelihood of
  length scale W_max / k (13 cm for Trinity's sonars at k = 30).
* The distance filter selects the particles within filter_above of the best one (probability above
  95 % of the best's) and drops readings that disagree with the map either way: shorter (an unmapped
  obstacle) or longer (a mapped wall that is gone), at most tracking_filter_max_sensors per particle,
  the largest disagreements first. With the absolute 95 % a known start on dynamic level 3 never
  reached 95 % (the moved walls hold the true pose near 0.85), the filter never ran and the pose was
  lost within 150 cycles; the cap keeps a wrong pose from explaining most of its sensors away.
  Each particle drops its own disagreements, so a particle off the pose ignores the readings that
  contradict it: on PIPCA's corridor a converged cloud then follows the encoders' drift (10 cm after
  15 m). tracking_filter_shared drops the previous best particle's disagreements for every particle
  instead, so all are compared on the same readings.

Searching stays literal because sharp weights collapse a uniform cloud onto the first plausible pose
within a few cycles, and a relative filter lets wrong poses drop the sensors that contradict them.
selection_power = 1 with tracking_filter = False is the thesis's algorithm throughout.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from bus import detmath

from localizer.alias import half_turn
from localizer.estimate import LocalizedRule, RuleTracker, dispersion, dispersion_about, second_mode
from localizer.motion import Kinematics, move, wrap
from localizer.sensor_model import Scratch, SensorModel, sensor_origins, thesis_similarity
from maps.polygon_map import FreeGrid

TWO_PI = 2.0 * np.pi
#: the calibrated rule's match at the estimate leaves out at most this share of the readings, those longer than the
#: map says by the most (a wall missing from the world)
MATCH_OUTLIER_SHARE = 0.25


@dataclass(frozen=True)
class MCLParams:
    """Every threshold of the thesis's localizer, with its value as default (§7.1: 77%, 30%, 95%).

    relocalize_below: best probability under which the worst `relocalize_fraction` particles are
    re-drawn uniformly. filter_above: particles whose probability (from the previous cycle) exceeds it
    run the distance filter, which drops sensor s when SS_s − SR_s > filter_margin_m + filter_margin_frac · SS_s
    (the real reading much shorter than the map predicts: an unmapped obstacle). selection_power,
    tracking_filter, tracking_filter_max_sensors and tracking_filter_shared shape the tracking mode (module
    docstring).
    """

    n_particles: int = 500
    selection_power: int = 30
    relocalize_below: float = 0.77
    relocalize_fraction: float = 0.30
    distance_filter: bool = True
    filter_above: float = 0.95
    filter_margin_m: float = 0.03
    filter_margin_frac: float = 0.15
    tracking_filter: bool = True
    tracking_filter_max_sensors: int = 6
    rule: LocalizedRule = field(default_factory=LocalizedRule)
    search_power: int = 1               # searching resamples in proportion to sim ** search_power (1: the thesis)
    estimate_mean: bool = False         # the estimate: the best particle (False, the thesis) or group_mean
    tracking_filter_shared: bool = False  # the tracking filter drops the previous best's sensors for every particle
    match_alpha: float = 0.0            # > 0: the readings' similarity at the estimate, on every sensor, smoothed with it,
    #                                     is judged by the rule and re-draws below relocalize_below (0: the thesis)


@dataclass
class Update:
    """The outcome of one sensor update: estimate pose (3,), probability, dispersion_m, grouped share,
    whether a relocalization re-draw happened, and the best particle's dropped sensors."""

    pose: np.ndarray
    probability: float
    dispersion_m: float
    grouped: float
    relocalized: bool
    filtered: np.ndarray          # (k,) int64 sensor indices
    filtered_readings_m: np.ndarray  # (k,)
    filtered_points_m: np.ndarray    # (k, 2) where those readings hit, on the map frame
    filtered_longer: np.ndarray      # (k,) bool: the reading was longer than the map predicts (a mapped wall missing)


class ThesisMCL:
    """Particles (N, 4): x_m, y_m, theta_rad, probability, kept sorted by decreasing probability.

    model simulates the sensors; free samples uniform poses (relocalization, uniform start); inside is
    the enclosed map area (particles outside it get similarity 0); rng is an R250 stream.
    """

    def __init__(self, model: SensorModel, free: FreeGrid, inside: FreeGrid, kinematics: Kinematics,
                 params: MCLParams, rng: Any):
        self.model, self.free, self.inside, self.kinematics, self.params, self.rng = \
            model, free, inside, kinematics, params, rng
        self.particles = np.zeros((params.n_particles, 4))
        self.tracker = RuleTracker(params.rule)
        self.tracking = False            # the resampling mode (module docstring)
        self.match_fast = 1.0            # the readings' smoothed similarity at the estimate (match_alpha > 0)
        self.alias = None                # a localizer.alias.AliasGuard on a half-turn aliased floor
        self.rival = None                # a localizer.rival.RivalCloud (calibrated rule, global start)
        self.peak = None                 # a localizer.peak.PeakTest (calibrated rule)
        self._span2 = model.layout.span2_m2
        self._scratch = Scratch()        # the similarity's work arrays, kept between updates

    # --- initial spread -----------------------------------------------------------------------
    def init_known(self, x_m: float, y_m: float, theta_rad: float, pos_std_m: float, theta_std_rad: float,
                   probability: float = 0.0) -> None:
        """Particles normally spread around a known pose, all with the given probability."""
        n = self.params.n_particles
        noise = np.asarray(self.rng.normal_array(3 * n, 0.0, 1.0)).reshape(3, n)
        self.particles = np.column_stack([x_m + pos_std_m * noise[0], y_m + pos_std_m * noise[1],
                                          wrap(theta_rad + theta_std_rad * noise[2]), np.full(n, probability)])
        self.tracker.streak = 0
        self.tracking = True
        self.match_fast = 1.0

    def init_uniform(self, within: np.ndarray | None = None) -> None:
        """Particles uniform over the free space (or over the free cells flagged in `within`, flat bool)."""
        self.particles = self._uniform(self.params.n_particles, within)
        self.tracker.streak = 0
        self.tracking = False
        self.match_fast = 1.0

    def _uniform(self, n: int, within: np.ndarray | None = None) -> np.ndarray:
        xy = self.free.sample(self.rng, n, within)
        theta = np.asarray(self.rng.uniform_array(n)) * TWO_PI - np.pi
        return np.column_stack([xy, theta, np.zeros(n)])

    # --- the cycle ----------------------------------------------------------------------------
    def motion(self, encoders: Mapping[str, float], dt_s: float) -> None:
        """Move every particle by one encoder reading through the kinematic model, with noise."""
        self.particles = move(self.particles, encoders, dt_s, self.kinematics, self.rng)
        if self.rival is not None:
            self.rival.motion(encoders, dt_s)

    def similarity(self, readings_m: np.ndarray, poses: np.ndarray, prior: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(S,) real readings (NaN = unusable), (N, 3) poses, (N,) prior probabilities ->
        (N,) similarity, (N, S) bool used sensors, (N, S) simulated readings."""
        p = self.params
        simulated = self.model.simulate(poses)
        usable = np.isfinite(readings_m)
        real = np.where(usable, readings_m, 0.0)
        relative = p.distance_filter and p.tracking_filter and self.tracking
        selected = prior > p.filter_above * (prior.max() if relative else 1.0) if p.distance_filter else None
        if usable.all() and (selected is None or not selected.any()):
            return self._similarity_all_used(real, poses, simulated)
        used = np.broadcast_to(usable, simulated.shape).copy()
        work, shape = self._scratch, simulated.shape
        unused = work.get("unused", shape, np.bool_)
        if p.distance_filter:
            excess, margin = work.get("excess", shape, np.float64), work.get("margin", shape, np.float64)
            np.subtract(simulated, real[None, :], out=excess)          # the gap SS - SR
            if relative:
                np.abs(excess, out=excess)
            np.multiply(p.filter_margin_frac, simulated, out=margin)
            np.add(p.filter_margin_m, margin, out=margin)
            np.subtract(excess, margin, out=excess)
            disagree = work.get("disagree", shape, np.bool_)
            np.greater(excess, 0.0, out=disagree)
            disagree &= selected[:, None]
            cap = p.tracking_filter_max_sensors
            if relative and cap < disagree.shape[1]:
                # the largest disagreements first: only rows with more than `cap` of them change
                over = np.flatnonzero(np.count_nonzero(disagree, axis=1) > cap)
                if over.size:
                    rank = np.argsort(np.argsort(-excess[over], axis=1, kind="stable"), axis=1, kind="stable")
                    disagree[over] &= rank < cap
            if relative and p.tracking_filter_shared:
                disagree[...] = disagree[int(np.argmax(prior))]
            np.logical_not(disagree, out=unused)
            used &= unused
        np.logical_not(used, out=unused)
        diff, span = work.get("diff", shape, np.float64), work.get("span", shape, np.float64)
        np.subtract(real[None, :], simulated, out=diff)
        np.copyto(diff, 0.0, where=unused)
        np.multiply(diff, diff, out=diff)
        w = np.sqrt(diff.sum(axis=1))
        np.copyto(span, self._span2[None, :])
        np.copyto(span, 0.0, where=unused)
        w_max = np.sqrt(span.sum(axis=1))
        ok = (w_max > 0) & self.inside.is_free(poses[:, :2])
        sim = np.where(ok, 1.0 - w / np.where(w_max > 0, w_max, 1.0), 0.0)
        return np.clip(sim, 0.0, 1.0), used, simulated

    def _similarity_all_used(self, real: np.ndarray, poses: np.ndarray, simulated: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`similarity` when every particle uses every sensor (all readings finite, no particle filtered):
        the same numbers without the masks; W_max is one row's sum, the same for every particle."""
        diff = np.subtract(real[None, :], simulated)
        np.multiply(diff, diff, out=diff)
        w = np.sqrt(diff.sum(axis=1))
        w_max = float(np.sqrt(self._span2[None, :].sum(axis=1))[0])
        used = np.ones(simulated.shape, dtype=np.bool_)
        if not w_max > 0:
            return np.zeros(poses.shape[0]), used, simulated
        sim = np.where(self.inside.is_free(poses[:, :2]), 1.0 - w / w_max, 0.0)
        return np.clip(sim, 0.0, 1.0, out=sim), used, simulated

    def resample(self, sim: np.ndarray) -> np.ndarray:
        """Roulette selection on the accumulated weight, sim or (tracking) sim ** selection_power (thesis:
        WA_p = Σ_{i>p} W_i, R uniform in [0, TW), take the particle with the largest WA below R); particles
        given sorted by decreasing sim.
        Returns (N,) indices into the sorted set."""
        n = sim.shape[0]
        power = self.params.selection_power if self.tracking else self.params.search_power
        cumulative = np.cumsum(integer_power(sim, power) if power != 1 else sim)
        total = cumulative[-1]
        if not total > 0:
            return np.arange(n)
        r = np.asarray(self.rng.uniform_array(n)) * total
        # WA_p < R  <=>  cumulative_p > TW - R ; the largest such WA is the first such p
        return np.minimum(np.searchsorted(cumulative, total - r, side="right"), n - 1)

    def update(self, readings_m: np.ndarray) -> Update:
        """One sensor update with (S,) real readings (NaN for an unusable sensor): similarity, sorting,
        resampling, estimate, relocalization, dispersion, the localized rule."""
        p = self.params
        readings_m = np.asarray(readings_m, dtype=np.float64)
        sim, used, simulated = self.similarity(readings_m, self.particles[:, :3], self.particles[:, 3])
        # sort by similarity, resample, sort again: the three permutations composed into one index
        index = np.argsort(-sim, kind="stable")
        index = index[self.resample(sim[index])]
        index = index[np.argsort(-sim[index], kind="stable")]
        particles = np.empty((index.shape[0], 4))
        np.take(self.particles[:, :3], index, axis=0, out=particles[:, :3])
        np.take(sim, index, out=particles[:, 3])
        best = int(index[0])
        used_best, simulated_best = used[best], simulated[best]
        best_pose, best_probability = particles[0, :3].copy(), float(particles[0, 3])
        if p.estimate_mean:
            best_pose = group_mean(particles, p.rule.group_radius_m, p.selection_power)
        filtered = np.flatnonzero(np.isfinite(readings_m) & ~used_best)
        relocalized = best_probability < p.relocalize_below
        if self.alias is not None and self.alias.update(readings_m, best_pose, self.tracker.travel_m):
            particles[:, :3] = half_turn(particles[:, :3], self.alias.centre)
            best_pose = half_turn(best_pose[None, :], self.alias.centre)[0]
        if p.match_alpha > 0:
            # the best particle is scored on the readings its distance filter kept; every reading judges the estimate
            self.match_fast += p.match_alpha * (self.match(readings_m, best_pose) - self.match_fast)
            relocalized = relocalized or self.match_fast < p.relocalize_below
        rival_wins = self.rival is not None and self.rival.update(readings_m, best_pose)
        if self.peak is not None:
            self.peak.update(readings_m, best_pose, self.tracker.travel_m)
        if relocalized or rival_wins:
            k = int(round(p.relocalize_fraction * particles.shape[0]))
            if k:
                particles[-k:] = self._uniform(k)
                if rival_wins:             # the rival explains the readings better: take its particles in instead
                    particles[-k:, :3], particles[-k:, 3] = self.rival.draw(k), 0.0
            relocalized = True
        self.particles = particles
        if p.estimate_mean:
            spread, grouped = dispersion_about(particles[:, :2], particles[:, 3], best_pose[:2], p.rule)
        else:
            spread, grouped = dispersion(particles[:, :2], particles[:, 3], 0, p.rule)
        second = 0.0 if p.rule.second_mode >= 1.0 else \
            second_mode(particles[:, :2], np.ones(particles.shape[0]), best_pose[:2], p.rule.group_radius_m)
        self.tracker.update(best_probability, spread, grouped, self.match_fast, second,
                            all(g is None or g.clear for g in (self.alias, self.rival, self.peak)))
        self.tracking = not relocalized and (self.tracking or self.tracker.localized)
        ox, oy = sensor_origins(best_pose[None, :], self.model.layout)
        angle = best_pose[2] + self.model.layout.yaw_rad[filtered]
        hits = readings_m[filtered]
        sin_a, cos_a = detmath.sincos(angle)
        points = np.column_stack([ox[0, filtered] + hits * cos_a, oy[0, filtered] + hits * sin_a])
        longer = hits > simulated_best[filtered]
        return Update(best_pose, best_probability, spread, grouped, relocalized, filtered.astype(np.int64),
                      hits, points.reshape(-1, 2), longer)

    def match(self, readings_m: np.ndarray, pose: np.ndarray) -> float:
        """The thesis's similarity of (S,) readings (NaN unusable) at one pose (3,) on every usable sensor but at most
        MATCH_OUTLIER_SHARE of them, those longer than the map says by the most beyond the distance filter's margin (a
        mapped wall gone: a minority of readings; a wrong pose is contradicted by shorter readings as well)."""
        p = self.params
        simulated = self.model.simulate(pose[None, :])
        excess = readings_m - simulated[0] - (p.filter_margin_m + p.filter_margin_frac * simulated[0])
        excess = np.where(np.isfinite(readings_m), excess, -np.inf)
        cap = int(MATCH_OUTLIER_SHARE * readings_m.shape[0])
        worst = np.argsort(-excess, kind="stable")[:cap]
        drop = worst[excess[worst] > 0]
        kept = readings_m.copy()
        kept[drop] = np.nan
        return float(thesis_similarity(kept, simulated, self._span2)[0])

    def replace_map(self, model: SensorModel, plan: Any) -> None:
        """Use an updated map from now on (functional/map_updates)."""
        self.model, self.free, self.inside = model, plan.free_grid, plan.inside_grid
        for guard in (self.rival, self.peak):
            if guard is not None:
                guard.replace_map(model, plan)

    # --- checkpoint ---------------------------------------------------------------------------
    def state(self) -> dict:
        state = {"particles": self.particles.copy(), "streak": int(self.tracker.streak), "tracking": self.tracking}
        if self.params.match_alpha > 0:
            state["match_fast"] = self.match_fast
        return state

    def restore(self, state: Mapping[str, Any]) -> None:
        self.particles = np.array(state["particles"], dtype=np.float64).reshape(-1, 4)
        self.tracker.streak = int(state["streak"])
        self.tracking = bool(state["tracking"])
        self.match_fast = float(state.get("match_fast", 1.0))


def group_mean(particles: np.ndarray, radius_m: float, power: int) -> np.ndarray:
    """(N, 4) particles sorted best first -> (3,) mean pose of those within radius_m of the best, weighted by
    probability ** power (θ by the circular mean): averages out the sensors' noise the single best keeps."""
    best = particles[0]
    near = (particles[:, 0] - best[0]) ** 2 + (particles[:, 1] - best[1]) ** 2 <= radius_m * radius_m
    w = np.where(near, integer_power(particles[:, 3], max(1, power)), 0.0)
    total = float(w.sum())
    if not total > 0:
        return best[:3].copy()
    theta = detmath.atan2(float((w * detmath.sin(particles[:, 2])).sum()), float((w * detmath.cos(particles[:, 2])).sum()))
    return np.array([float((w * particles[:, 0]).sum()) / total, float((w * particles[:, 1]).sum()) / total, float(theta)])


def integer_power(x: np.ndarray, k: int) -> np.ndarray:
    """x ** k for an integer k >= 1 by repeated squaring: products only, so the bits do not depend on libm."""
    result, base = None, np.asarray(x, dtype=np.float64)
    while True:
        if k & 1:
            result = base if result is None else result * base
        k >>= 1
        if not k:
            return result
        base = base * base
