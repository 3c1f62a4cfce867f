"""The control system's own environment representation: polygonal walls, free space, regions, topology."""
from maps.polygon_map import FreeGrid, PolygonMap, Wall
from maps.regions import Regions
from maps.topology import Topology

__all__ = ["FreeGrid", "PolygonMap", "Regions", "Topology", "Wall"]
