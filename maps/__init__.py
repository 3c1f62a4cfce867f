"""The control system's own environment representation: polygonal walls, free space, occupancy matrix,
regions, topology."""
from maps.grid import OccupancyGrid
from maps.polygon_map import FreeGrid, PolygonMap, Wall
from maps.regions import RegionRaster, Regions
from maps.topology import RegionGraph, Topology

__all__ = ["FreeGrid", "OccupancyGrid", "PolygonMap", "RegionGraph", "RegionRaster", "Regions", "Topology", "Wall"]
