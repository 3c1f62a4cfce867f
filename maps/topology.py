"""The topological graph of a map: region nodes (type, state, name) and their adjacency."""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from bus.errors import ScenarioError

NODE_TYPES = ("room", "door", "light_furniture", "heavy_furniture")


@dataclass(frozen=True)
class Node:
    """A region of the topology: id, type (NODE_TYPES), state ('open'/'closed' or '-'), name."""

    id: int
    type: str
    state: str
    name: str


@dataclass(frozen=True)
class Topology:
    """Nodes in file order and undirected edges as sorted (a, b) id pairs, a < b."""

    nodes: tuple[Node, ...]
    edges: tuple[tuple[int, int], ...]

    def neighbours(self, node_id: int) -> tuple[int, ...]:
        out = [b for a, b in self.edges if a == node_id] + [a for a, b in self.edges if b == node_id]
        return tuple(sorted(out))

    def node(self, node_id: int) -> Node:
        for n in self.nodes:
            if n.id == node_id:
                return n
        raise KeyError(node_id)


def load_topology(path: Path) -> Topology:
    """Read a topology file: `region <id> <type> <state> <name>` lines, then `adjacency` and a symmetric
    0/1 matrix, one row per region in the same order; '#' starts a comment."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(file, "maps.topology", f"cannot be read ({exc})", "check the file name in [maps]") from exc
    nodes: list[Node] = []
    rows: list[list[int]] = []
    in_matrix = False
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"line {number}"
        if line == "adjacency":
            in_matrix = True
            continue
        if not in_matrix:
            parts = line.split()
            if len(parts) != 5 or parts[0] != "region":
                raise ScenarioError(file, where, f"expected 'region <id> <type> <state> <name>', got {line!r}",
                                    "see docs/scenario-format.md")
            try:
                node_id = int(parts[1])
            except ValueError:
                raise ScenarioError(file, where, f"region id {parts[1]!r} is not an integer", "use integer ids") from None
            if parts[2] not in NODE_TYPES:
                raise ScenarioError(file, where, f"unknown region type {parts[2]!r}", f"use one of {NODE_TYPES}")
            nodes.append(Node(node_id, parts[2], parts[3], parts[4]))
        else:
            try:
                row = [int(v) for v in line.split()]
            except ValueError:
                raise ScenarioError(file, where, "adjacency rows hold 0/1 integers", "fix the row") from None
            if len(row) != len(nodes) or any(v not in (0, 1) for v in row):
                raise ScenarioError(file, where, f"an adjacency row needs {len(nodes)} values of 0 or 1",
                                    "write one column per region")
            rows.append(row)
    if len(rows) != len(nodes):
        raise ScenarioError(file, "adjacency", f"{len(rows)} rows for {len(nodes)} regions",
                            "write one adjacency row per region after the 'adjacency' line")
    ids = [n.id for n in nodes]
    if len(set(ids)) != len(ids):
        raise ScenarioError(file, "region", "duplicate region id", "give each region its own id")
    edges = []
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            if v != rows[j][i]:
                raise ScenarioError(file, "adjacency", f"matrix is not symmetric at ({ids[i]}, {ids[j]})",
                                    "adjacency is undirected: make both entries equal")
            if v and i < j:
                edges.append((min(ids[i], ids[j]), max(ids[i], ids[j])))
    return Topology(tuple(nodes), tuple(sorted(edges)))


class RegionGraph:
    """The topology as a weighted graph for the pre-plan: an edge costs the distance (m) between the two
    regions' centroids; heavy furniture and closed doors cannot be passed."""

    def __init__(self, topology: Topology, centres_m: Mapping[int, tuple[float, float]]):
        self.topology = topology
        self.centres_m = {k: (float(v[0]), float(v[1])) for k, v in centres_m.items()}
        self.doors = {n.name: n.id for n in topology.nodes if n.type == "door"}

    def initial_door_states(self) -> dict[str, str]:
        """Door name -> 'open' | 'closed', as the topology file gives them ('-' counts as open)."""
        return {n.name: ("closed" if n.state == "closed" else "open") for n in self.topology.nodes if n.type == "door"}

    def blocked(self, door_states: Mapping[str, str]) -> frozenset[int]:
        """Ids of the regions that cannot be passed: heavy furniture and the doors closed in door_states."""
        return frozenset(n.id for n in self.topology.nodes if n.type == "heavy_furniture"
                         or (n.type == "door" and door_states.get(n.name) == "closed"))

    def route(self, start: int, goal: int, blocked: frozenset[int]) -> tuple[int, ...] | None:
        """Dijkstra from region `start` to region `goal` (ties broken by region id); None when no route.

        The start and goal regions themselves are always allowed."""
        if start == goal:
            return (start,)
        best = {start: 0.0}
        previous: dict[int, int] = {}
        heap = [(0.0, start)]
        done: set[int] = set()
        while heap:
            cost, node = heapq.heappop(heap)
            if node in done:
                continue
            if node == goal:
                path = [goal]
                while path[-1] != start:
                    path.append(previous[path[-1]])
                return tuple(reversed(path))
            done.add(node)
            ax, ay = self.centres_m[node]
            for other in self.topology.neighbours(node):
                if other in done or (other in blocked and other != goal):
                    continue
                bx, by = self.centres_m[other]
                step = math.sqrt((bx - ax) * (bx - ax) + (by - ay) * (by - ay))
                if cost + step < best.get(other, math.inf):
                    best[other] = cost + step
                    previous[other] = node
                    heapq.heappush(heap, (cost + step, other))
        return None
