"""MMPT, the topological position monitor (thesis §6.2.5.2): which region of the regions DXF holds the estimate."""
from __future__ import annotations

from maps.regions import Regions
from maps.topology import Topology


class RegionMonitor:
    """Regions (and the topology's names for them, when given) -> the region of a position."""

    def __init__(self, regions: Regions | None, topology: Topology | None = None):
        self.regions = regions
        nodes = topology.nodes if topology is not None else ()
        self.names = {n.id: n.name for n in nodes}
        self.doors = frozenset(n.id for n in nodes if n.type == "door")

    def region(self, x_m: float, y_m: float) -> tuple[int, str]:
        """(region_id, name) of the region holding the point: a door where a door region overlaps a room
        (docs/scenario-format.md), else the first in file order; (-1, "") outside every region or
        without a regions file. Without a topology the name is `region_<id>`."""
        if self.regions is None:
            return -1, ""
        ids = self.regions.holding(float(x_m), float(y_m))
        if not ids:
            return -1, ""
        doors = [rid for rid in ids if rid in self.doors]
        region_id = int((doors or ids)[0])
        return region_id, self.names.get(region_id, f"region_{region_id}")

    def entry(self, x_m: float, y_m: float) -> dict:
        """The `functional/region` entry."""
        region_id, name = self.region(x_m, y_m)
        return {"region_id": region_id, "name": name}
