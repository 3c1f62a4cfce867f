"""A modern Monte Carlo localizer beside the thesis's: likelihood-field or beam sensor model, low-variance
resampling, KLD-sampling of the particle count and augmented MCL (w_slow / w_fast) random injection
(Thrun, Burgard & Fox, Probabilistic Robotics, ch. 4, 6, 8), or the sonar-cone model (localizer.cone); a
confident wrong pose is noticed by the readings' match at the estimate (re-draws recovery_fraction). Same arrays-in, arrays-out contract as
ThesisMCL; `probability` is the thesis's similarity of the estimate pose, so the localized rule means
the same for both."""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from bus import detmath
from localizer.alias import half_turn
from localizer.cone import ConeModel
from localizer.estimate import RuleTracker, second_mode
from localizer.likelihood import DistanceField
from localizer.mcl import Update
from localizer.motion import Kinematics, move, wrap
from localizer.sensor_model import SensorModel, sensor_origins, thesis_similarity

TWO_PI = 2.0 * math.pi


def kld_count(k: np.ndarray, err: float, z: float) -> np.ndarray:
    """Particles needed so that the K-L divergence to the true posterior stays below err with quantile z,
    for k occupied bins (Fox 2003): (k-1)/(2 err) (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) z)^3."""
    km1 = np.maximum(np.asarray(k, dtype=np.float64) - 1.0, 1.0)
    a = 2.0 / (9.0 * km1)
    base = 1.0 - a + np.sqrt(a) * z
    return np.where(np.asarray(k) > 1, km1 / (2.0 * err) * base * base * base, 1.0)


class AMCL:
    """Particles (n, 4): x_m, y_m, theta_rad, normalised weight; n adapts in [min_particles, particles]."""

    def __init__(self, model: SensorModel, plan: Any, kinematics: Kinematics, config: Any, rng: Any):
        self.model, self.kinematics, self.c, self.rng = model, kinematics, config, rng
        self.free, self.inside = plan.free_grid, plan.inside_grid
        self.field = DistanceField(plan.segments_m, plan.bounds_m, config.table_cell_m, cap_m=4 * config.sigma_hit_m)
        self.tracker = RuleTracker(config.rule())
        self.particles = np.zeros((config.particles, 4))
        self.w_slow = 0.0
        self.w_fast = 0.0
        self.match_fast = 1.0             # the estimate's similarity, smoothed with alpha_fast (recovery)
        self.alias = None                 # a localizer.alias.AliasGuard on a half-turn aliased floor
        self.rival = None                 # a localizer.rival.RivalCloud (calibrated rule, global start)
        self.peak = None                  # a localizer.peak.PeakTest (calibrated rule)
        self.bounds_m = plan.bounds_m
        self.cone = self._cone(model)

    # --- initial spread and motion ------------------------------------------------------------
    def init_known(self, x_m: float, y_m: float, theta_rad: float, pos_std_m: float, theta_std_rad: float,
                   probability: float = 0.0) -> None:
        n = self.c.particles
        noise = np.asarray(self.rng.normal_array(3 * n, 0.0, 1.0)).reshape(3, n)
        self.particles = np.column_stack([x_m + pos_std_m * noise[0], y_m + pos_std_m * noise[1],
                                          wrap(theta_rad + theta_std_rad * noise[2]), np.full(n, 1.0 / n)])
        self.tracker.streak = 0

    def init_uniform(self, within: np.ndarray | None = None) -> None:
        n = self.c.particles
        self.particles = np.column_stack([self._uniform(n, within), np.full(n, 1.0 / n)])
        self.tracker.streak = 0

    def _uniform(self, n: int, within: np.ndarray | None = None) -> np.ndarray:
        xy = self.free.sample(self.rng, n, within)
        return np.column_stack([xy, np.asarray(self.rng.uniform_array(n)) * TWO_PI - math.pi])

    def motion(self, encoders: Mapping[str, float], dt_s: float) -> None:
        self.particles = move(self.particles, encoders, dt_s, self.kinematics, self.rng)
        if self.rival is not None:
            self.rival.motion(encoders, dt_s)

    def _cone(self, model: SensorModel) -> ConeModel | None:
        c = self.c
        if c.likelihood != "cone":
            return None
        return ConeModel(model, self.bounds_m, c.cone_beams, c.table_cell_m, c.table_n_theta)

    def replace_map(self, model: SensorModel, plan: Any) -> None:
        self.model, self.free, self.inside = model, plan.free_grid, plan.inside_grid
        self.cone = self._cone(model)
        for guard in (self.rival, self.peak):
            if guard is not None:
                guard.replace_map(model, plan)
        self.field = DistanceField(plan.segments_m, plan.bounds_m, self.c.table_cell_m, cap_m=4 * self.c.sigma_hit_m)

    # --- sensor model -------------------------------------------------------------------------
    def log_likelihood(self, readings_m: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, int]:
        """(S,) readings (NaN unusable), (N, 3) poses -> (N,) log-likelihood and the number of beams used."""
        c, lay = self.c, self.model.layout
        usable = np.isfinite(readings_m)
        z = np.where(usable, readings_m, 0.0)
        if c.likelihood == "field":
            usable &= z < lay.max_m                       # max-range readings carry no endpoint
            ox, oy = sensor_origins(poses, lay)
            angle = poses[:, 2:3] + lay.yaw_rad[None, :]
            sin_a, cos_a = detmath.sincos(angle)
            ex, ey = ox + z[None, :] * cos_a, oy + z[None, :] * sin_a
            d = self.field.lookup(ex, ey)
            p = c.z_hit * detmath.exp(-(d * d) / (2.0 * c.sigma_hit_m ** 2)) + c.z_rand / lay.max_m[None, :]
        elif c.likelihood == "cone":
            density = self.cone.likelihood(z, poses, c.sigma_hit_m)
            at_max = (z[None, :] >= lay.max_m[None, :]) & (self.cone.shortest(poses) >= lay.max_m[None, :])
            p = c.z_hit * density + c.z_rand / lay.max_m[None, :] + np.where(at_max, 1.0, 0.0)
        else:
            expected = self.model.simulate(poses)
            sigma = c.sigma_hit_m + lay.error[None, :] * expected
            diff = z[None, :] - expected
            gauss = detmath.exp(-(diff * diff) / (2.0 * sigma * sigma)) / (sigma * math.sqrt(TWO_PI))
            at_max = (z[None, :] >= lay.max_m[None, :]) & (expected >= lay.max_m[None, :])
            p = c.z_hit * gauss + c.z_rand / lay.max_m[None, :] + np.where(at_max, 1.0, 0.0)
        logp = np.where(usable[None, :], detmath.log(p), 0.0)
        ll = logp.sum(axis=1)
        used = int(np.count_nonzero(usable))
        if c.likelihood_beams and used > c.likelihood_beams:
            ll = ll * (c.likelihood_beams / used)         # neighbouring beams' errors are not independent
        ll = np.where(self.inside.is_free(poses[:, :2]), ll, -np.inf)
        return ll, used

    def thesis_similarity(self, readings_m: np.ndarray, pose: np.ndarray) -> float:
        """The thesis's similarity of (S,) readings (NaN unusable) at one pose (3,), on every usable sensor."""
        return float(thesis_similarity(readings_m, self.model.simulate(pose[None, :]), self.model.layout.span2_m2)[0])

    # --- resampling ---------------------------------------------------------------------------
    def _bins(self, p: np.ndarray) -> np.ndarray:
        c = self.c
        bx = np.floor(p[:, 0] / c.kld_bin_m).astype(np.int64)
        by = np.floor(p[:, 1] / c.kld_bin_m).astype(np.int64)
        bt = np.floor((p[:, 2] + math.pi) / c.kld_bin_rad).astype(np.int64)
        return (bx * 1_000_003 + by) * 1_009 + bt

    def resample(self, weights: np.ndarray, p_random: float) -> np.ndarray:
        """Low-variance resampling of `particles` candidates, visited in random order, cut at the KLD count;
        each kept particle is replaced by a uniform one with probability p_random. Returns (n, 3) poses."""
        c = self.c
        n_max = c.particles
        start = float(self.rng.uniform()) / n_max
        cumulative = np.cumsum(weights)
        cumulative = cumulative / cumulative[-1]
        pointers = start + np.arange(n_max) / n_max
        chosen = np.minimum(np.searchsorted(cumulative, pointers, side="right"), weights.shape[0] - 1)
        order = np.argsort(np.asarray(self.rng.uniform_array(n_max)), kind="stable")
        candidates = self.particles[chosen[order], :3]
        bins = self._bins(candidates)
        _, first = np.unique(bins, return_index=True)
        new_bin = np.zeros(n_max, dtype=np.int64)
        new_bin[first] = 1
        k = np.cumsum(new_bin)
        need = kld_count(k, c.kld_err, c.kld_z)
        enough = (np.arange(1, n_max + 1) >= need) & (np.arange(1, n_max + 1) >= c.min_particles)
        n = int(np.argmax(enough)) + 1 if enough.any() else n_max
        poses = candidates[:n].copy()
        inject = np.asarray(self.rng.uniform_array(n)) < p_random
        if inject.any():
            poses[inject] = self._uniform(int(np.count_nonzero(inject)))
        return poses

    # --- the cycle ----------------------------------------------------------------------------
    def update(self, readings_m: np.ndarray) -> Update:
        c = self.c
        readings_m = np.asarray(readings_m, dtype=np.float64)
        ll, used = self.log_likelihood(readings_m, self.particles[:, :3])
        top = float(np.max(ll))
        if not np.isfinite(top):
            weights = np.full(ll.shape[0], 1.0 / ll.shape[0])
            w_avg = 0.0
        else:
            raw = detmath.exp(ll - top)
            weights = raw / raw.sum()
            per_beam = detmath.exp(np.where(np.isfinite(ll), ll, -1e300) / max(used, 1))
            w_avg = float(per_beam.mean())
        self.w_slow = w_avg if self.w_slow == 0.0 else self.w_slow + c.alpha_slow * (w_avg - self.w_slow)
        self.w_fast = w_avg if self.w_fast == 0.0 else self.w_fast + c.alpha_fast * (w_avg - self.w_fast)
        self.particles[:, 3] = weights
        pose, spread, grouped = self.estimate()
        if self.alias is not None and self.alias.update(readings_m, pose, self.tracker.travel_m):
            self.particles[:, :3] = half_turn(self.particles[:, :3], self.alias.centre)
            pose = half_turn(pose[None, :], self.alias.centre)[0]
        probability = self.thesis_similarity(readings_m, pose)
        rival_wins = self.rival is not None and self.rival.update(readings_m, pose)
        if self.peak is not None:
            self.peak.update(readings_m, pose, self.tracker.travel_m)
        if c.localized_rule == "calibrated":
            # one pose's similarity scatters about the calibrated mean; its smoothed value is what the rule judges
            smoothed = self.match_fast + c.alpha_fast * (probability - self.match_fast)
            second = 0.0 if self.tracker.rule.second_mode >= 1.0 else \
                second_mode(self.particles[:, :2], weights, pose[:2], c.group_radius_m)
            self.tracker.update(smoothed, spread, grouped, smoothed, second,
                                all(g is None or g.clear for g in (self.alias, self.rival, self.peak)))
        else:
            self.tracker.update(probability, spread, grouped)
        p_random = max(0.0, 1.0 - self.w_fast / self.w_slow) if self.w_slow > 0 else 0.0
        if c.recovery == "none":
            p_random = 0.0
        else:
            # a cloud grouped on a wrong pose keeps w_fast near w_slow; the readings' match at the estimate,
            # smoothed, falling under the re-draw threshold (calibrated: the true pose's 1 % quantile) notices it
            self.match_fast += c.alpha_fast * (probability - self.match_fast)
            if self.match_fast < c.relocalize_below:
                p_random = max(p_random, c.recovery_fraction)
        poses = self.resample(weights, p_random)
        if rival_wins:                    # the rival explains the readings better: a share of its particles taken in
            k = max(1, int(round(c.relocalize_fraction * poses.shape[0])))
            poses[-k:] = self.rival.draw(k)
        self.particles = np.column_stack([poses, np.full(poses.shape[0], 1.0 / poses.shape[0])])
        empty = np.zeros(0, dtype=np.int64)
        return Update(pose, probability, spread, grouped, p_random > 0, empty, np.zeros(0), np.zeros((0, 2)),
                      np.zeros(0, dtype=bool))

    def estimate(self) -> tuple[np.ndarray, float, float]:
        """Weighted mean of the particles within 2 group radii of the heaviest particle of the heaviest
        position bin (2 group radii square; θ by the circular mean), the weighted mean distance of all
        particles to it, and the weight share within one group radius."""
        p, radius = self.particles, self.c.group_radius_m
        w = p[:, 3]
        cell = 2.0 * radius
        keys = np.floor(p[:, 0] / cell).astype(np.int64) * 1_000_003 + np.floor(p[:, 1] / cell).astype(np.int64)
        _, inverse = np.unique(keys, return_inverse=True)
        mass = np.bincount(inverse, weights=w)
        in_top = inverse == int(np.argmax(mass))
        best = int(np.argmax(np.where(in_top, w, -1.0)))
        d = np.sqrt((p[:, 0] - p[best, 0]) ** 2 + (p[:, 1] - p[best, 1]) ** 2)
        near = d <= 2 * radius
        wn = w * near
        total = wn.sum()
        x = float((wn * p[:, 0]).sum() / total)
        y = float((wn * p[:, 1]).sum() / total)
        sin_t, cos_t = detmath.sincos(p[:, 2])
        theta = float(detmath.atan2((wn * sin_t).sum(), (wn * cos_t).sum()))
        de = np.sqrt((p[:, 0] - x) ** 2 + (p[:, 1] - y) ** 2)
        spread = float((w * de).sum() / w.sum())
        grouped = float((w * (de <= radius)).sum() / w.sum())
        return np.array([x, y, theta]), spread, grouped

    # --- checkpoint ---------------------------------------------------------------------------
    def state(self) -> dict:
        return {"particles": self.particles.copy(), "streak": int(self.tracker.streak),
                "w_slow": self.w_slow, "w_fast": self.w_fast, "match_fast": self.match_fast}

    def restore(self, state: Mapping[str, Any]) -> None:
        self.particles = np.array(state["particles"], dtype=np.float64).reshape(-1, 4)
        self.tracker.streak = int(state["streak"])
        self.w_slow, self.w_fast = float(state["w_slow"]), float(state["w_fast"])
        self.match_fast = float(state.get("match_fast", 1.0))
