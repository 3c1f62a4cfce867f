"""The world's doors: the door regions of the scenario's topology file with their outlines from its regions
DXF (the files `[maps]` names, read here by the world's own reader); a closed door is a solid prism."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bus.errors import ScenarioError

UNIT_SCALE = {0: 1.0, 4: 0.001, 5: 0.01, 6: 1.0}     # $INSUNITS code -> metres per unit
UNIT_NAMES = {"mm": 4, "cm": 5, "m": 6}


@dataclass(frozen=True)
class DoorSpec:
    """A door: its topology name, region id, outline (k, 2) in metres and whether it starts closed."""

    name: str
    region_id: int
    outline_m: tuple[tuple[float, float], ...]
    closed: bool

    @property
    def solid_name(self) -> str:
        """The name of its solid in the world while it is closed."""
        return f"door:{self.name}"


def _topology_doors(path: Path) -> list[tuple[int, str, bool]]:
    """(region id, name, closed) of the `region <id> door <state> <name>` lines of a topology file."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(path), "maps.topology", f"cannot be read ({exc})", "check the file name in [maps]") from exc
    doors = []
    for number, raw in enumerate(text.splitlines(), start=1):
        parts = raw.split("#", 1)[0].split()
        if parts == ["adjacency"]:
            break
        if len(parts) == 5 and parts[0] == "region" and parts[2] == "door":
            try:
                doors.append((int(parts[1]), parts[4], parts[3] == "closed"))
            except ValueError:
                raise ScenarioError(str(path), f"line {number}", f"region id {parts[1]!r} is not an integer",
                                    "use integer ids") from None
    return doors


def _outlines(path: Path, units: str | None) -> dict[int, np.ndarray]:
    """Region id -> outline (k, 2) in metres of the closed polylines on REGION_<id> layers."""
    import ezdxf
    if not path.is_file():
        raise ScenarioError(str(path), "maps.regions", "file not found", "check the file name in [maps]")
    try:
        doc = ezdxf.readfile(path)
    except (OSError, ezdxf.DXFError) as exc:
        raise ScenarioError(str(path), "maps.regions", f"not a readable DXF ({exc})", "save it as DXF R2000 or newer") from exc
    code = UNIT_NAMES.get(units) if units else int(doc.header.get("$INSUNITS", 0))
    if code not in UNIT_SCALE:
        raise ScenarioError(str(path), "maps.regions $INSUNITS", f"drawing units code {code} is not metres, cm or mm",
                            "set $INSUNITS = 6 (metres), or units = \"m\" in [maps]")
    out = {}
    for entity in doc.modelspace():
        layer = entity.dxf.layer.upper()
        if not layer.startswith("REGION_") or entity.dxftype() != "LWPOLYLINE":
            continue
        try:
            region_id = int(layer[len("REGION_"):])
        except ValueError:
            continue
        pts = np.array([(p[0], p[1]) for p in entity.get_points("xy")], dtype=np.float64) * UNIT_SCALE[code]
        if pts.shape[0] > 2 and np.array_equal(pts[0], pts[-1]):
            pts = pts[:-1]
        out[region_id] = pts
    return out


def load_doors(scenario: Any) -> dict[str, DoorSpec]:
    """The doors of the scenario's [maps] topology and regions (none when either is missing), by name."""
    maps = scenario.section("maps")
    if "topology" not in maps or "regions" not in maps:
        return {}
    topology, regions = scenario.resolve(maps["topology"]), scenario.resolve(maps["regions"])
    outlines = _outlines(regions, maps.get("units"))
    doors = {}
    for region_id, name, closed in _topology_doors(topology):
        if region_id not in outlines or outlines[region_id].shape[0] < 3:
            raise ScenarioError(str(regions), "maps.regions", f"door {name!r} (region {region_id}) has no outline",
                                f"draw a closed LWPOLYLINE on layer REGION_{region_id}")
        doors[name] = DoorSpec(name, region_id, tuple(map(tuple, outlines[region_id].tolist())), closed)
    return doors
