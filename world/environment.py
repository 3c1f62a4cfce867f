"""The world's geometry at one instant: named solids, their combined mesh, batched ray casts, collisions."""
from __future__ import annotations

import math

import numpy as np
import shapely
import trimesh
from shapely.geometry.base import BaseGeometry

from world.shapes import Solid, place

#: Ray distances are rounded to this many decimals (1e-9 m) after the exact float64 re-computation.
DISTANCE_DECIMALS = 9
#: The cells (m) of the remembered clearances that let a footprint far from every solid skip its test.
CLEARANCE_CELL_M = 0.02
CLEARANCE_BLOCK = 8
_CELL_HALF_DIAGONAL_M = CLEARANCE_CELL_M * math.sqrt(0.5)


class Environment:
    """Named solids placed at poses (x_m, y_m, theta_rad), in insertion order, and named vertical
    cylinders (the moving obstacles) that are cast against analytically, so moving them costs no
    rebuild.

    The combined triangle mesh and the Embree scene are rebuilt lazily after any change; a ray cast
    takes every ray of a tick in one call. Embree (float32, ISA picked at run time) only chooses the
    first triangle each ray hits; the distance to that triangle's plane is then re-computed in float64
    with elementwise operations and rounded to 1e-9 m, so readings do not depend on Embree's ISA.
    """

    def __init__(self) -> None:
        self._solids: dict[str, Solid] = {}
        self._poses: dict[str, tuple[float, float, float]] = {}
        self._placed: dict[str, tuple[np.ndarray, BaseGeometry]] = {}
        self._cylinders: dict[str, tuple[float, float]] = {}     # name -> (radius_m, height_m)
        self._dirty = True
        self._solids_version = 0
        self._cylinder_points = None       # shapely points of the cylinders' centres, made when first needed

    # editing -----------------------------------------------------------------------------------
    def __contains__(self, name: str) -> bool:
        return name in self._poses

    @property
    def names(self) -> tuple[str, ...]:
        """Solids then cylinders, each in insertion order."""
        return tuple(self._solids) + tuple(self._cylinders)

    def pose(self, name: str) -> tuple[float, float, float]:
        return self._poses[name]

    def add(self, name: str, solid: Solid, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        if name in self:
            raise KeyError(f"object {name!r} already exists")
        self._solids[name] = solid
        self.move(name, pose)

    def add_cylinder(self, name: str, radius_m: float, height_m: float, pose: tuple[float, float, float]) -> None:
        """A vertical cylinder standing on z = 0 at pose (its heading is kept for the truth only)."""
        if name in self:
            raise KeyError(f"object {name!r} already exists")
        self._cylinders[name] = (float(radius_m), float(height_m))
        self.move(name, pose)

    def remove(self, name: str) -> None:
        del self._poses[name]
        self._cylinder_points = None
        if self._cylinders.pop(name, None) is None:
            del self._solids[name], self._placed[name]
        self._dirty = True
        self._solids_version += 1

    def move(self, name: str, pose: tuple[float, float, float]) -> None:
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        if name in self._cylinders:
            if self._poses.get(name) != pose:
                self._cylinder_points = None
            self._poses[name] = pose
            return
        if self._poses.get(name) == pose and name in self._placed:
            return
        self._poses[name] = pose
        self._placed[name] = place(self._solids[name], pose)
        self._dirty = True
        self._solids_version += 1

    # derived structures ------------------------------------------------------------------------
    def _rebuild(self) -> None:
        names = list(self._solids)
        vertices, faces, owners, offset = [], [], [], 0
        for i, name in enumerate(names):
            v = self._placed[name][0]
            f = self._solids[name].faces
            vertices.append(v)
            faces.append(f + offset)
            owners.append(np.full(f.shape[0], i, dtype=np.int64))
            offset += v.shape[0]
        self._names = names
        if faces:
            self._vertices = np.vstack(vertices)
            self._faces = np.vstack(faces)
            self._owners = np.concatenate(owners)
            self._ray_mesh = trimesh.Trimesh(self._vertices, self._faces, process=False, validate=False)
            tri = self._vertices[self._faces]
            self._v0 = tri[:, 0]
            e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
            self._normals = np.column_stack([e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1],
                                             e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
                                             e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]])
        else:
            self._faces = np.zeros((0, 3), dtype=np.int64)
            self._ray_mesh = None
        self._caster = None         # built at the first cast (_ray_caster)
        outlines = [self._placed[n][1] for n in names]
        self._tree = shapely.STRtree(outlines)
        self._outlines = outlines
        self._clearance_m: dict[tuple[int, int], np.ndarray] = {}   # block -> its cells' clearances (m)
        self._union = None                                          # the outlines' union, made when first needed
        self._dirty = False

    @property
    def triangle_count(self) -> int:
        if self._dirty:
            self._rebuild()
        return int(self._faces.shape[0])

    def mesh(self) -> trimesh.Trimesh:
        """The combined mesh (for export and display)."""
        if self._dirty:
            self._rebuild()
        return trimesh.Trimesh(self._vertices, self._faces, process=False)

    def _ray_caster(self):
        """Embree's intersector of the combined mesh, None when there is none. Embree is imported here, not
        with the module, and only for rays: the scenario loader checks every role (the world's start pose
        too), and a control role may run on a host with no Embree wheel (arm64)."""
        if self._caster is None and self._ray_mesh is not None:
            from trimesh.ray.ray_pyembree import RayMeshIntersector
            self._caster = RayMeshIntersector(self._ray_mesh)
        return self._caster

    # queries -----------------------------------------------------------------------------------
    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hits of rays (n, 3) origins and unit directions, m: (distance (n,) float64 m, inf when
        nothing is hit; owner (n,) int index into `names`, -1 when nothing is hit), in one Embree call."""
        if self._dirty:
            self._rebuild()
        n = origins.shape[0]
        distance = np.full(n, np.inf)
        owner = np.full(n, -1, dtype=np.int64)
        caster = self._ray_caster()
        if caster is None or n == 0:
            return distance, owner
        tri = np.asarray(caster.intersects_first(origins, directions), dtype=np.int64)
        hit = np.flatnonzero(tri >= 0)
        if hit.size:
            t_ids = tri[hit]
            nrm, v0 = self._normals[t_ids], self._v0[t_ids]
            o, d = origins[hit], directions[hit]
            num = nrm[:, 0] * (v0[:, 0] - o[:, 0]) + nrm[:, 1] * (v0[:, 1] - o[:, 1]) + nrm[:, 2] * (v0[:, 2] - o[:, 2])
            den = nrm[:, 0] * d[:, 0] + nrm[:, 1] * d[:, 1] + nrm[:, 2] * d[:, 2]
            t = np.round(num / den, DISTANCE_DECIMALS)
            good = t >= 0
            distance[hit[good]] = t[good]
            owner[hit[good]] = self._owners[t_ids[good]]
        if self._cylinders:
            names = list(self._cylinders)
            centres = np.array([self._poses[name][:2] for name in names], dtype=np.float64)
            sizes = np.array([self._cylinders[name] for name in names], dtype=np.float64)
            t = _cylinder_hits(origins, directions, centres, sizes[:, 0], sizes[:, 1])
            first = np.argmin(t, axis=1)                 # the first cylinder of the nearest hits, as in file order
            nearest = t[np.arange(n), first]
            closer = nearest < distance
            distance[closer] = nearest[closer]
            owner[closer] = len(self._solids) + first[closer]
        return distance, owner

    def owner_name(self, index: int) -> str:
        return self.names[index]

    @property
    def solids_version(self) -> int:
        """A number that changes whenever a solid is added, moved or removed (not when a cylinder moves)."""
        return self._solids_version

    @property
    def has_cylinders(self) -> bool:
        return bool(self._cylinders)

    def clear_of_solids(self, x_m: float, y_m: float, radius_m: float) -> bool:
        """True when no solid's outline comes within radius_m of (x_m, y_m), judged from the distance of the
        centre of the CLEARANCE_CELL_M cell holding the point to the nearest outline, with the cell's half
        diagonal as margin; False when it may (then test the shape). The distances are computed for a block
        of CLEARANCE_BLOCK x CLEARANCE_BLOCK cells at a time and remembered until the solids change."""
        if self._dirty:
            self._rebuild()
        ix, iy = math.floor(x_m / CLEARANCE_CELL_M), math.floor(y_m / CLEARANCE_CELL_M)
        block = (ix // CLEARANCE_BLOCK, iy // CLEARANCE_BLOCK)
        clearance = self._clearance_m.get(block)
        if clearance is None:
            clearance = self._clearance_m[block] = self._block_clearance(block)
        return float(clearance[ix % CLEARANCE_BLOCK, iy % CLEARANCE_BLOCK]) - _CELL_HALF_DIAGONAL_M > radius_m + 1e-6

    def _block_clearance(self, block: tuple[int, int]) -> np.ndarray:
        """(CLEARANCE_BLOCK, CLEARANCE_BLOCK) distances (m) from the cells' centres to the solids' outlines."""
        if not self._outlines:
            return np.full((CLEARANCE_BLOCK, CLEARANCE_BLOCK), np.inf)
        if self._union is None:
            self._union = shapely.union_all(self._outlines)
        k = np.arange(CLEARANCE_BLOCK, dtype=np.float64)
        xs = (block[0] * CLEARANCE_BLOCK + k + 0.5) * CLEARANCE_CELL_M
        ys = (block[1] * CLEARANCE_BLOCK + k + 0.5) * CLEARANCE_CELL_M
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return shapely.distance(self._union, shapely.points(gx.ravel(), gy.ravel())).reshape(gx.shape)

    def collision(self, footprint: BaseGeometry, ignore: frozenset[str] = frozenset(),
                  solids_free: bool = False) -> str | None:
        """The first object (insertion order) whose outline intersects the footprint, or None. solids_free:
        the caller knows that no solid intersects it (the same footprint at the same solids_version), so
        only the cylinders are tested."""
        if self._dirty:
            self._rebuild()
        if not solids_free:
            for i in sorted(int(k) for k in self._tree.query(footprint, predicate="intersects")):
                if self._names[i] not in ignore:
                    return self._names[i]
        if self._cylinders:
            names = list(self._cylinders)
            if self._cylinder_points is None:                 # the cylinders' centres since they last moved
                self._cylinder_points = shapely.points(np.array([self._poses[name][:2] for name in names],
                                                                dtype=np.float64))
            gaps = shapely.distance(footprint, self._cylinder_points)   # one GEOS distance per cylinder
            for name, gap in zip(names, gaps.tolist()):
                if name not in ignore and gap <= self._cylinders[name][0]:
                    return name
        return None


def _cylinder_hits(o: np.ndarray, d: np.ndarray, centres_m: np.ndarray, radius_m: np.ndarray,
                   height_m: np.ndarray) -> np.ndarray:
    """Distances (n, k) m along rays o + t d (n, 3) to the sides of k vertical cylinders at centres_m
    (k, 2) with radius_m, height_m (k,) (inf = miss); a ray starting inside reads 0."""
    px, py = o[:, 0:1] - centres_m[None, :, 0], o[:, 1:2] - centres_m[None, :, 1]
    dx, dy = d[:, 0:1], d[:, 1:2]
    a = dx * dx + dy * dy
    b = px * dx + py * dy
    c = px * px + py * py - radius_m * radius_m
    disc = b * b - a * c
    ok = (disc >= 0) & (a > 0)
    root = np.sqrt(np.where(ok, disc, 0.0))
    t = np.where(c <= 0, 0.0, (-b - root) / np.where(a > 0, a, 1.0))
    z = o[:, 2:3] + t * d[:, 2:3]
    hit = ok & (t >= 0) & (z >= 0) & (z <= height_m)
    return np.where(hit, np.round(t, DISTANCE_DECIMALS), np.inf)
