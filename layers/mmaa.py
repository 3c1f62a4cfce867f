"""MMAA, the map-change monitor (thesis §6.2.5.2, Fig. 6.5): unmapped static obstacles into the map, and
mapped walls the sensors see through out of it (the thesis's future work, Tab. 7.10).

Insertion, as the thesis describes it: each filtered reading of the best particle (a reading much
shorter than the map predicts) is a point (x, y) where it hit. A new point within `merge_m` +
`merge_range_frac` x its range of a live one refreshes that one (its life back to T; the two merge
into their mean position, weighted by the hits); otherwise it joins the live list LP with life T.
Every reading decrements every life; at 0 a point leaves LP. Every N readings the live points seen
at least `min_hits` times move to the definitive list LD (merged the same way). LD is grouped by
nearest neighbour (single linkage at `cluster_m`), each group outlined as a band `pad_m` wide on
either side of the segments joining its points within `cluster_m` (the faces the sensors saw; the
band's outer ring, holes filled) and simplified by Douglas–Peucker (`simplify_m`) into a polygon; the polygons enter the
map when a plan ends or when a confirmed point of LD lies within `path_clearance_m` of the path still
to drive (which also asks for a new plan).

Moving obstacles stay out, and smeared hits are cleaned: a sonar returns the nearest echo in its cone,
so every reading of every sensor (from the estimated pose) carves free space in its cone up to the
reading minus `carve_margin_m` (the cone at least `carve_width_m` and at most `carve_cone_max_m`
wide). A near reading takes precedence over a far one: a point is carved only by a cone that passes
it no farther away than the range the point was seen from (a hit placed on a far sensor's axis, off
the real face, is cleaned by nearer readings; a near hit is not erased by a far cone's random rays
that missed it). A live point carved leaves LP; an LD point carved `carve_misses` times (a mover
that walked away) is dropped, and only LD points that have survived `confirm_readings` readings
count. A polygon already in the map that later readings see through (`filtered.longer`)
`removal_evidence` times more often than they end on it is taken out again. When the localization
is lost, LP and LD are dropped (`forget`): they were placed from a wrong pose.

Removal: a filtered reading longer than the map predicts crosses the mapped walls between the sensor
and its hit. A reading that ends outside the walls' bounding box is no evidence: beyond the map's
outline lies no place the map could hold, and cutting an outer wall would leave it enclosing nothing
(a sonar without an echo, or a pose gone wrong, sees "through" it). Each crossing (not within
`end_margin_m` of a wall's ends, where door jambs and the estimate's error make it ambiguous, nor at a
grazing angle below `min_crossing_sine`) adds evidence to the `piece_m` long piece of the wall it
crosses, and every reading that ends on a piece counts against it; a piece whose evidence exceeds its confirmations by `removal_evidence` is gone, and the
wall is cut back to its remaining runs (`remove` of the wall's id, `add` of `<id>~<j>` per run: open
chains, or boxes `wall_thickness_m` thick when that is given).

All geometry is + - * / and sqrt on float64 (the cones' tangent from bus.detmath), except the outlines (GEOS, double precision, no
run-time dispatch).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import LineString, Polygon

from bus import detmath
from maps.polygon_map import Wall

PREFIX = "mmaa_"


@dataclass(frozen=True)
class MMAAConfig:
    """The monitor's thresholds (thesis: T = 5; N, the rest ours). Lengths in metres, counts in readings."""

    life_readings: int = 5
    commit_every: int = 20
    merge_m: float = 0.01
    merge_range_frac: float = 0.10
    min_hits: int = 4
    cluster_m: float = 0.08
    min_cluster_points: int = 4
    pad_m: float = 0.01
    simplify_m: float = 0.01
    path_clearance_m: float = 0.06
    confirm_readings: int = 20
    carve_width_m: float = 0.01
    carve_cone_max_m: float = 0.30
    carve_margin_m: float = 0.03
    carve_misses: int = 2
    removal_evidence: int = 6
    piece_m: float = 0.05
    end_margin_m: float = 0.05
    min_crossing_sine: float = 0.5
    wall_thickness_m: float = 0.0


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) points, (s, 2) segment starts and ends -> (n, s) distance to each segment and (n, s) the
    position along it (0..1)."""
    d = b - a
    length2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    px = points[:, 0:1] - a[None, :, 0]
    py = points[:, 1:2] - a[None, :, 1]
    t = (px * d[None, :, 0] + py * d[None, :, 1]) / np.where(length2 > 0, length2, 1.0)[None, :]
    t = np.clip(t, 0.0, 1.0)
    ex = px - t * d[None, :, 0]
    ey = py - t * d[None, :, 1]
    return np.sqrt(ex * ex + ey * ey), t


def crossings(ray_a: np.ndarray, ray_b: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(r, 2) ray starts/ends, (s, 2) segment starts/ends -> (r, s) bool: the ray crosses the segment; (r, s)
    the crossing's position along the segment (0..1) and along the ray (0..1); (r, s) |sin| of the angle
    between ray and segment."""
    r = ray_b - ray_a
    s = seg_b - seg_a
    denom = r[:, None, 0] * s[None, :, 1] - r[:, None, 1] * s[None, :, 0]
    qx = seg_a[None, :, 0] - ray_a[:, None, 0]
    qy = seg_a[None, :, 1] - ray_a[:, None, 1]
    safe = np.where(denom != 0, denom, 1.0)
    t_ray = (qx * s[None, :, 1] - qy * s[None, :, 0]) / safe
    u_seg = (qx * r[:, None, 1] - qy * r[:, None, 0]) / safe
    hit = (denom != 0) & (t_ray >= 0) & (t_ray <= 1) & (u_seg >= 0) & (u_seg <= 1)
    norms = np.sqrt((r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]))[:, None] * \
        np.sqrt((s[:, 0] * s[:, 0] + s[:, 1] * s[:, 1]))[None, :]
    sine = np.abs(denom) / np.where(norms > 0, norms, 1.0)
    return hit, u_seg, t_ray, sine


def cluster(points: np.ndarray, radius_m: float) -> np.ndarray:
    """(n, 2) -> (n,) int64 group labels by single linkage (nearest neighbour within radius_m), numbered in
    order of each group's first point."""
    n = points.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return labels
    dx = points[:, 0:1] - points[None, :, 0]
    dy = points[:, 1:2] - points[None, :, 1]
    near = dx * dx + dy * dy <= radius_m * radius_m
    group = 0
    for seed in range(n):
        if labels[seed] >= 0:
            continue
        labels[seed] = group
        frontier = np.array([seed])
        while frontier.size:
            reach = near[frontier].any(axis=0) & (labels < 0)
            labels[reach] = group
            frontier = np.flatnonzero(reach)
        group += 1
    return labels


def neighbour_edges(points: np.ndarray, radius_m: float) -> list[tuple[int, int]]:
    """(n, 2) -> every pair (i, j), i < j, of points within radius_m of each other, in index order."""
    dx = points[:, 0:1] - points[None, :, 0]
    dy = points[:, 1:2] - points[None, :, 1]
    near = np.triu(dx * dx + dy * dy <= radius_m * radius_m, k=1)
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(near))]


def outline(points: np.ndarray, config: MMAAConfig) -> np.ndarray | None:
    """(n, 2) points of one obstacle -> (k, 2) polygon outline (counter-clockwise, not closed): the outer
    ring of a band pad_m either side of the segments joining the points within cluster_m of each other
    (the faces seen; a face seen all round closes and is filled), simplified; None when the points do not
    make one."""
    if points.shape[0] < config.min_cluster_points:
        return None
    edges = [(tuple(points[i]), tuple(points[j])) for i, j in neighbour_edges(points, config.cluster_m)]
    if not edges:
        return None
    band = shapely.geometry.MultiLineString(edges).buffer(config.pad_m, quad_segs=2)
    if not isinstance(band, Polygon):
        band = max(getattr(band, "geoms", []), key=lambda g: g.area, default=None)
    if band is None or band.is_empty:
        return None
    shape = Polygon(band.exterior).simplify(config.simplify_m, preserve_topology=True)
    if not isinstance(shape, Polygon) or shape.is_empty or shape.area <= 0:
        return None
    ring = shapely.geometry.polygon.orient(shape, 1.0).exterior
    pts = np.asarray(ring.coords, dtype=np.float64)[:-1]
    return pts if pts.shape[0] >= 3 else None


@dataclass
class Inserted:
    """A polygon MMAA put into the map: its id, outline (k, 2), the LD points it came from, see-through count."""

    id: str
    points_m: np.ndarray
    source_m: np.ndarray
    evidence: int = 0


class ChangeMonitor:
    """The monitor's lists and the edits it made. `walls` are the mapped walls (centre lines) it may cut."""

    def __init__(self, config: MMAAConfig, walls: Sequence[Wall]):
        self.config = config
        self.walls = tuple(w for w in walls if not w.solid)
        self.readings = 0
        self.live = np.zeros((0, 2))
        self.live_life = np.zeros(0, dtype=np.int64)
        self.live_hits = np.zeros(0, dtype=np.int64)
        self.live_range = np.zeros(0)           # the shortest range each live point was seen from (m)
        self.definitive = np.zeros((0, 2))
        self.def_hits = np.zeros(0, dtype=np.int64)
        self.def_range = np.zeros(0)
        self.def_misses = np.zeros(0, dtype=np.int64)
        self.def_since = np.zeros(0, dtype=np.int64)
        self.inserted: list[Inserted] = []
        self.removed: list[str] = []          # ids taken out of the map (walls and inserted polygons), in order
        self.next_id = 0
        self.version = 0
        self.ops: list[dict] = []
        self._half_tan_of: tuple[bytes | None, np.ndarray] = (None, np.zeros(0))
        sizes = [max(1, int(np.ceil(self._length(w) / config.piece_m))) for w in self.walls]
        self._piece_starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self._set_pieces(np.zeros((2, int(self._piece_starts[-1])), dtype=np.int64),
                         np.zeros(int(self._piece_starts[-1]), dtype=bool))
        segs = [w.segments() for w in self.walls]
        self._wall_segments = np.vstack(segs) if segs else np.zeros((0, 4))
        self._segment_wall = np.concatenate([np.full(s.shape[0], i) for i, s in enumerate(segs)]) if segs \
            else np.zeros(0, dtype=np.int64)
        d = self._wall_segments[:, 2:4] - self._wall_segments[:, 0:2]
        self._segment_length = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        self._segment_dx, self._segment_dy = d[:, 0].copy(), d[:, 1].copy()
        first_segment = np.searchsorted(self._segment_wall, np.arange(len(self.walls)))
        self._segment_offset = np.array([float(self._segment_length[first_segment[w]:i].sum())   # along its wall, m
                                         for i, w in enumerate(self._segment_wall.tolist())], dtype=np.float64)
        self._wall_length = np.array([self._length(w) for w in self.walls])
        ends = self._wall_segments.reshape(-1, 2)
        self._bounds_m = (ends.min(axis=0), ends.max(axis=0)) if ends.shape[0] else (np.zeros(2), np.zeros(2))

    def _set_pieces(self, counts: np.ndarray, gone: np.ndarray) -> None:
        """The wall pieces' (2, p) int64 evidence and confirmations and (p,) bool gone, wall after wall;
        `_pieces`, `_seen` and `_gone` are each wall's views of them."""
        self._piece_counts, self._piece_gone = counts, gone
        walls = list(zip(self._piece_starts[:-1].tolist(), self._piece_starts[1:].tolist()))
        self._pieces = [counts[0, a:b] for a, b in walls]
        self._seen = [counts[1, a:b] for a, b in walls]
        self._gone = [gone[a:b] for a, b in walls]

    @staticmethod
    def _length(wall: Wall) -> float:
        s = wall.segments()
        return float(np.sqrt((s[:, 2] - s[:, 0]) ** 2 + (s[:, 3] - s[:, 1]) ** 2).sum())

    # --- insertion --------------------------------------------------------------------------------
    def observe(self, points_m: np.ndarray, longer: np.ndarray, origins_m: np.ndarray, max_range_m: np.ndarray,
                readings_m: np.ndarray) -> None:
        """One filtered reading of the best particle (while localized): (k, 2) hit points, (k,) longer
        flags, (k, 2) sensor origins, (k,) max ranges and (k,) readings."""
        c = self.config
        self.readings += 1
        self.live_life = self.live_life - 1
        shorter = ~longer & (readings_m < max_range_m)
        for p, r in zip(points_m[shorter], readings_m[shorter]):
            near = self._merge_index(self.live, p, r)
            if near is not None:
                self.live[near] = self._mean(self.live[near], int(self.live_hits[near]), p, 1)
                self.live_life[near] = c.life_readings
                self.live_hits[near] += 1
                self.live_range[near] = min(self.live_range[near], r)
                continue
            self.live = np.vstack([self.live, p[None, :]])
            self.live_life = np.append(self.live_life, c.life_readings)
            self.live_hits = np.append(self.live_hits, 1)
            self.live_range = np.append(self.live_range, r)
        self._keep_live(self.live_life > 0)
        lo, hi = self._bounds_m
        through = longer & np.all((points_m >= lo) & (points_m <= hi), axis=1)
        if through.any():
            o, h, r = origins_m[through], points_m[through], readings_m[through]
            scale = np.clip((r - c.carve_margin_m) / np.where(r > 0, r, 1.0), 0.0, 1.0)
            self._see_through(o, o + (h - o) * scale[:, None])
        if self.readings % c.commit_every == 0:
            self._promote()

    def _merge_index(self, points: np.ndarray, p: np.ndarray, range_m: float) -> int | None:
        """The nearest of (n, 2) points within merge_m + merge_range_frac * range_m of p, or None."""
        if points.shape[0] == 0:
            return None
        c = self.config
        dx, dy = points[:, 0] - p[0], points[:, 1] - p[1]
        d2 = dx * dx + dy * dy
        near = int(np.argmin(d2))
        radius = c.merge_m + c.merge_range_frac * float(range_m)
        return near if d2[near] <= radius * radius else None

    @staticmethod
    def _mean(a: np.ndarray, a_hits: int, b: np.ndarray, b_hits: int) -> np.ndarray:
        """The mean position of a (seen a_hits times) and b (b_hits times)."""
        return (a * a_hits + b * b_hits) / (a_hits + b_hits)

    def _keep_live(self, keep: np.ndarray) -> None:
        self.live, self.live_life = self.live[keep], self.live_life[keep]
        self.live_hits, self.live_range = self.live_hits[keep], self.live_range[keep]

    def _keep_definitive(self, keep: np.ndarray) -> None:
        self.definitive, self.def_misses, self.def_since = \
            self.definitive[keep], self.def_misses[keep], self.def_since[keep]
        self.def_hits, self.def_range = self.def_hits[keep], self.def_range[keep]

    def _promote(self) -> None:
        """Every N readings: live points seen often enough move to LD (merged into an LD point as into LP,
        which renews it)."""
        c = self.config
        move = self.live_hits >= c.min_hits
        for p, hits, r in zip(self.live[move], self.live_hits[move], self.live_range[move]):
            near = self._merge_index(self.definitive, p, r)
            if near is not None:
                self.definitive[near] = self._mean(self.definitive[near], int(self.def_hits[near]), p, int(hits))
                self.def_hits[near] += hits
                self.def_range[near] = min(self.def_range[near], r)
                self.def_misses[near] = 0
                continue
            self.definitive = np.vstack([self.definitive, p[None, :]])
            self.def_misses = np.append(self.def_misses, 0)
            self.def_since = np.append(self.def_since, self.readings)
            self.def_hits = np.append(self.def_hits, hits)
            self.def_range = np.append(self.def_range, r)
        self._keep_live(~move)

    def carve(self, origins_m: np.ndarray, angles_cos_sin: np.ndarray, ranges_m: np.ndarray,
              max_m: np.ndarray, aperture_rad: np.ndarray | None = None) -> None:
        """Free space in every sensor's cone, from its (s, 2) origin in direction (s, 2) (cos, sin) up to
        its (s,) reading minus carve_margin_m, the cone (s,) aperture_rad wide (None: only the axis, the
        cone carve_width_m wide): live points there leave LP, LD points gain a miss; only points seen from
        at least as far as the cone passes them (the near reading wins). A reading below its (s,) max_m
        that ends on a mapped wall confirms it (against its removal)."""
        c = self.config
        reach = ranges_m - c.carve_margin_m
        ok = np.isfinite(ranges_m) & (reach > 0)
        if not ok.any():
            return
        hits = ok & (ranges_m < max_m)
        self._confirm(origins_m[hits], angles_cos_sin[hits], ranges_m[hits])
        half = np.zeros(ranges_m.shape[0]) if aperture_rad is None else self._half_tan(aperture_rad)
        cones = (origins_m[ok], angles_cos_sin[ok], reach[ok], half[ok])
        if self.live.shape[0]:
            self._keep_live(~self._in_cones(self.live, self.live_range, *cones))
        if self.definitive.shape[0]:
            self.def_misses = self.def_misses + self._in_cones(self.definitive, self.def_range, *cones)
            self._keep_definitive(self.def_misses < c.carve_misses)

    def _half_tan(self, aperture_rad: np.ndarray) -> np.ndarray:
        """(s,) tan of half of each aperture (rad), remembered for the last apertures asked (a sensor's
        aperture does not change from one reading to the next)."""
        a = 0.5 * np.asarray(aperture_rad, dtype=np.float64)
        key = a.tobytes()
        if self._half_tan_of[0] != key:
            s, c = detmath.sincos(a)
            self._half_tan_of = (key, s / c)
        return self._half_tan_of[1]

    def _in_cones(self, points: np.ndarray, seen_from_m: np.ndarray, origins: np.ndarray, directions: np.ndarray,
                  reach_m: np.ndarray, half_tan: np.ndarray) -> np.ndarray:
        """(n,) bool: the point lies in a cone (apex origin, axis direction, length reach_m, half-width
        t * half_tan at distance t, within [carve_width_m, carve_cone_max_m] / 2) no farther along its axis
        than the range it was seen from."""
        c = self.config
        px = points[:, 0:1] - origins[None, :, 0]
        py = points[:, 1:2] - origins[None, :, 1]
        t = px * directions[None, :, 0] + py * directions[None, :, 1]
        lateral = np.abs(px * directions[None, :, 1] - py * directions[None, :, 0])
        width = np.clip(t * half_tan[None, :], 0.5 * c.carve_width_m, 0.5 * c.carve_cone_max_m)
        inside = (t > 0) & (t <= reach_m[None, :]) & (lateral <= width) & (t <= seen_from_m[:, None])
        return inside.any(axis=1)

    def forget(self) -> None:
        """Drop the live and definitive points (not what is already in the map): the pose they were placed
        from is no longer trusted (the localization was lost, e.g. the robot was carried away)."""
        self._keep_live(np.zeros(self.live.shape[0], dtype=bool))
        self._keep_definitive(np.zeros(self.definitive.shape[0], dtype=bool))

    def confirmed(self) -> np.ndarray:
        """(m,) bool: the LD points that have survived confirm_readings readings."""
        return self.readings - self.def_since >= self.config.confirm_readings

    def near_path(self, path_m: np.ndarray) -> bool:
        """Whether a confirmed LD point lies within path_clearance_m of the (j, 2) polyline still to drive."""
        pts = self.definitive[self.confirmed()]
        if pts.shape[0] == 0 or path_m.shape[0] == 0:
            return False
        path = path_m if path_m.shape[0] > 1 else np.vstack([path_m, path_m])
        d, _ = _segment_distance(pts, path[:-1], path[1:])
        return bool((d <= self.config.path_clearance_m).any())

    # --- removal ----------------------------------------------------------------------------------
    def _see_through(self, origins_m: np.ndarray, hits_m: np.ndarray) -> None:
        """Readings longer than the map (origins to hits, (r, 2) each): evidence against the wall pieces and
        inserted polygons they cross (not near a wall's ends, not at a grazing angle)."""
        pieces = self._wall_crossings(origins_m, hits_m, ends=True, grazing=True)
        np.add.at(self._piece_counts[0], pieces, 1)
        for poly in self.inserted:
            ring = np.vstack([poly.points_m, poly.points_m[:1]])
            hit, _, _, _ = crossings(origins_m, hits_m, ring[:-1], ring[1:])
            poly.evidence += int(hit.any(axis=1).sum())

    def _confirm(self, origins_m: np.ndarray, directions: np.ndarray, ranges_m: np.ndarray) -> None:
        """Readings that end on a mapped wall piece or an inserted polygon (within carve_margin_m) count
        against removing it."""
        margin = self.config.carve_margin_m
        reach = ranges_m + margin
        a, b = origins_m, origins_m + directions * reach[:, None]
        near_end = lambda t, rays: t * reach[rays] >= (ranges_m - margin)[rays]   # noqa: E731
        pieces = self._wall_crossings(a, b, ends=False, grazing=False, at_end=near_end)
        np.add.at(self._piece_counts[1], pieces, 1)
        for poly in self.inserted:
            ring = np.vstack([poly.points_m, poly.points_m[:1]])
            hit, _, t, _ = crossings(a, b, ring[:-1], ring[1:])
            poly.evidence -= int((hit & (t * reach[:, None] >= (ranges_m - margin)[:, None])).any(axis=1).sum())

    def _wall_crossings(self, a: np.ndarray, b: np.ndarray, ends: bool, grazing: bool, at_end=None
                        ) -> np.ndarray:
        """The flat piece index (int64) of every crossing of the rays a -> b with the mapped walls,
        ray order then segment order; `ends` skips crossings within end_margin_m of a wall's ends, `grazing`
        those at a sine below min_crossing_sine, `at_end(t, rays)` keeps only the positions t along the rays
        (indices `rays`) it allows. The operations of `crossings` on each pair, the sine and the end test
        only where the ray crosses."""
        c = self.config
        if self._wall_segments.shape[0] == 0 or a.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        seg = self._wall_segments
        r = b - a
        s0, s1 = self._segment_dx[None, :], self._segment_dy[None, :]
        r0, r1 = r[:, 0:1], r[:, 1:2]
        denom = r0 * s1 - r1 * s0
        qx = seg[None, :, 0] - a[:, 0:1]
        qy = seg[None, :, 1] - a[:, 1:2]
        nonzero = denom != 0
        safe = np.where(nonzero, denom, 1.0)
        t_ray = (qx * s1 - qy * s0) / safe
        u_seg = (qx * r1 - qy * r0) / safe
        hit = nonzero & (t_ray >= 0) & (t_ray <= 1) & (u_seg >= 0) & (u_seg <= 1)
        rays, segs = np.nonzero(hit)
        if rays.size == 0:
            return np.zeros(0, dtype=np.int64)
        keep = np.ones(rays.size, dtype=bool)
        if grazing:
            ray_norm = np.sqrt(r[rays, 0] * r[rays, 0] + r[rays, 1] * r[rays, 1])
            norms = ray_norm * self._segment_length[segs]
            keep &= np.abs(denom[rays, segs]) / np.where(norms > 0, norms, 1.0) >= c.min_crossing_sine
        if at_end is not None:
            keep &= at_end(t_ray[rays, segs], rays)
        rays, segs = rays[keep], segs[keep]
        wall = self._segment_wall[segs]
        along = self._segment_offset[segs] + u_seg[rays, segs] * self._segment_length[segs]
        if ends:
            inside = (along >= c.end_margin_m) & (along <= self._wall_length[wall] - c.end_margin_m)
            wall, along = wall[inside], along[inside]
        first = self._piece_starts[wall]
        piece = np.minimum((along / c.piece_m).astype(np.int64), self._piece_starts[wall + 1] - first - 1)
        return first + piece

    # --- into the map -----------------------------------------------------------------------------
    def commit(self) -> bool:
        """Put the confirmed LD groups into the map (merged with an inserted polygon they touch) and apply
        removals with enough evidence. Returns whether the map's edits changed."""
        c = self.config
        changed = False
        for w, pieces in enumerate(self._pieces):
            gone = pieces - self._seen[w] >= c.removal_evidence
            if (gone & ~self._gone[w]).any():
                self._gone[w] |= gone
                changed = True
                if self.walls[w].id not in self.removed:
                    self.removed.append(self.walls[w].id)
        for poly in list(self.inserted):
            if poly.evidence >= c.removal_evidence:
                self.inserted.remove(poly)
                self.removed.append(poly.id)
                changed = True
        confirmed = self.confirmed()
        pts = self.definitive[confirmed]
        if pts.shape[0]:
            labels = cluster(pts, c.cluster_m)
            used = np.zeros(pts.shape[0], dtype=bool)
            for g in range(int(labels.max()) + 1):
                group = pts[labels == g]
                target = self._touching(group)
                source = group if target is None else np.vstack([target.source_m, group])
                shape = outline(source, c)
                if shape is None:
                    continue
                used |= labels == g
                changed = True
                if target is None:
                    self.inserted.append(Inserted(f"{PREFIX}{self.next_id}", shape, source))
                    self.next_id += 1
                else:
                    target.points_m, target.source_m, target.evidence = shape, source, 0
            index = np.flatnonzero(confirmed)[used]
            keep = np.ones(self.definitive.shape[0], dtype=bool)
            keep[index] = False
            self._keep_definitive(keep)
        if changed:
            self.version += 1
            self.ops = self._ops()
        return changed

    def _touching(self, group: np.ndarray) -> Inserted | None:
        """The first inserted polygon within cluster_m of any point of the group."""
        for poly in self.inserted:
            ring = np.vstack([poly.points_m, poly.points_m[:1]])
            d, _ = _segment_distance(group, ring[:-1], ring[1:])
            if (d <= self.config.cluster_m).any():
                return poly
        return None

    def _runs(self, w: int) -> list[np.ndarray]:
        """The remaining runs of wall w as (k, 2) chains, pieces gone cut out."""
        wall, gone = self.walls[w], self._gone[w]
        line = LineString(wall.points_m.tolist() + ([wall.points_m[0].tolist()] if wall.closed else []))
        length, piece = line.length, self.config.piece_m
        runs, start = [], None
        for k in range(gone.shape[0] + 1):
            if k < gone.shape[0] and not gone[k]:
                start = k if start is None else start
                continue
            if start is not None:
                a, b = start * piece, min(k * piece, length)
                sub = shapely.ops.substring(line, a, b)
                if sub.length > 0:
                    runs.append(np.asarray(sub.coords, dtype=np.float64))
                start = None
        return runs

    def _ops(self) -> list[dict]:
        """Every edit since the start, for `functional/map_updates` (maps.PolygonMap.with_updates)."""
        ops: list[dict] = []
        half = self.config.wall_thickness_m / 2
        for w, gone in enumerate(self._gone):
            if not gone.any():
                continue
            wall_id = self.walls[w].id
            ops.append({"op": "remove", "id": wall_id})
            for j, run in enumerate(self._runs(w)):
                if half > 0:
                    box = LineString(run.tolist()).buffer(half, cap_style="square", join_style="mitre")
                    pts = np.asarray(shapely.geometry.polygon.orient(box, 1.0).exterior.coords)[:-1]
                    ops.append({"op": "add", "id": f"{wall_id}~{j}", "points_m": pts, "closed": True})
                else:
                    ops.append({"op": "add", "id": f"{wall_id}~{j}", "points_m": run, "closed": False})
        for poly in self.inserted:
            ops.append({"op": "add", "id": poly.id, "points_m": poly.points_m, "closed": True})
        return ops

    # --- entries and checkpoint -------------------------------------------------------------------
    def map_updates(self) -> dict:
        """The `functional/map_updates` entry."""
        return {"version": int(self.version), "ops": [dict(op) for op in self.ops]}

    def entry(self) -> dict:
        """The `functional/mmaa` entry."""
        return {"live_m": self.live.copy(), "definitive_m": self.definitive.copy(),
                "inserted": [{"id": p.id, "points_m": p.points_m.copy()} for p in self.inserted],
                "removed": list(self.removed)}

    def state(self) -> dict[str, Any]:
        """The lists as a few arrays (a checkpoint encodes it every tick): `live` (n, 3) x, y, range m and
        `live_counts` (n, 2) life, hits; `definitive` (m, 3) x, y, range m and `def_counts` (m, 3) hits,
        misses, since; `pieces` (2, p) evidence and confirmations and `gone` (p,) of every wall piece,
        wall after wall."""
        return {"readings": self.readings,
                "live": np.column_stack([self.live, self.live_range]),
                "live_counts": np.column_stack([self.live_life, self.live_hits]),
                "definitive": np.column_stack([self.definitive, self.def_range]),
                "def_counts": np.column_stack([self.def_hits, self.def_misses, self.def_since]),
                "next_id": self.next_id, "version": self.version, "removed": list(self.removed),
                "pieces": self._piece_counts, "gone": self._piece_gone,
                "inserted": [{"id": p.id, "points_m": p.points_m, "source_m": p.source_m, "evidence": p.evidence}
                             for p in self.inserted]}

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a `state()` value; raises ValueError when its pieces do not fit these walls."""
        self.readings = int(state["readings"])
        live = np.array(state["live"], dtype=np.float64).reshape(-1, 3)
        live_counts = np.array(state["live_counts"], dtype=np.int64).reshape(-1, 2)
        self.live, self.live_range = live[:, 0:2].copy(), live[:, 2].copy()
        self.live_life, self.live_hits = live_counts[:, 0].copy(), live_counts[:, 1].copy()
        definitive = np.array(state["definitive"], dtype=np.float64).reshape(-1, 3)
        def_counts = np.array(state["def_counts"], dtype=np.int64).reshape(-1, 3)
        self.definitive, self.def_range = definitive[:, 0:2].copy(), definitive[:, 2].copy()
        self.def_hits, self.def_misses, self.def_since = (def_counts[:, k].copy() for k in range(3))
        self.next_id, self.version = int(state["next_id"]), int(state["version"])
        self.removed = list(state["removed"])
        counts = np.array(state["pieces"], dtype=np.int64)
        gone = np.array(state["gone"], dtype=bool)
        if counts.shape != self._piece_counts.shape or gone.shape != self._piece_gone.shape:
            raise ValueError(f"MMAA state fields pieces {counts.shape} and gone {gone.shape} do not fit these walls' "
                             f"{self._piece_counts.shape} and {self._piece_gone.shape}: a checkpoint of another map")
        self._set_pieces(counts, gone)
        self.inserted = [Inserted(p["id"], np.array(p["points_m"], dtype=np.float64).reshape(-1, 2),
                                  np.array(p["source_m"], dtype=np.float64).reshape(-1, 2), int(p["evidence"]))
                         for p in state["inserted"]]
        self.ops = self._ops()
