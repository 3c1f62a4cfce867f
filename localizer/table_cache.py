"""Range tables kept on disk between runs, so that a localizer starts without rebuilding its table.

A file holds one table: a JSON header line (the key, the table's shape and the SHA-256 of its bytes) and
then the uint16 table, C order, little-endian. The key is the SHA-256 of the map's segments, the table's
bounds, range, cell and angle count, and of the code that builds tables (RangeTable._build and
bus/detmath.py): a table built by other code is never reused. A file whose header, size or checksum does
not match is not trusted: the table is rebuilt and the file replaced. Files are written to a temporary
name and renamed, so a reader never sees half a file.

The folder is $SIMROB_CACHE_DIR, else $XDG_CACHE_HOME/simrob, else ~/.cache/simrob; tables go in its
`range_tables/` (45 MB for Trinity at 1 cm and 360 angles). SIMROB_CACHE_DIR="" turns the cache off.
When the folder cannot be written the table is built and used without being kept.
"""
from __future__ import annotations

import hashlib
import inspect
import json
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from bus import detmath

MAGIC = "simrob-range-table-1"


def cache_dir() -> Path | None:
    """The folder of range tables, or None when the cache is off (SIMROB_CACHE_DIR set empty)."""
    given = os.environ.get("SIMROB_CACHE_DIR")
    if given is not None:
        return Path(given) / "range_tables" if given else None
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "simrob" / "range_tables"


def _code_digest(build: Callable) -> str:
    """SHA-256 of the table builder's source and of detmath's source: a change to either changes keys."""
    h = hashlib.sha256(inspect.getsource(build).encode())
    h.update(Path(detmath.__file__).read_bytes())
    return h.hexdigest()


def table_key(segments_m: np.ndarray, bounds_m: tuple, max_m: float, cell_m: float, n_theta: int,
              build: Callable) -> str:
    """The hex key of a table: map digest, parameters and the builder's code digest."""
    h = hashlib.sha256(MAGIC.encode())
    h.update(np.ascontiguousarray(segments_m, dtype="<f8").tobytes())
    h.update(json.dumps([[float(b) for b in bounds_m], float(max_m), float(cell_m), int(n_theta)]).encode())
    h.update(_code_digest(build).encode())
    return h.hexdigest()


def load(path: Path, key: str, shape: tuple[int, int, int]) -> np.ndarray | None:
    """The table stored at path when its header names `key` and `shape` and its bytes match their
    checksum; None otherwise (missing, stale, truncated or corrupt)."""
    try:
        with open(path, "rb") as f:
            header = json.loads(f.readline().decode())
            data = f.read()
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(header, dict) or header.get("magic") != MAGIC or header.get("key") != key \
            or header.get("shape") != list(shape):
        return None
    if len(data) != int(np.prod(shape)) * 2 or hashlib.sha256(data).hexdigest() != header.get("sha256"):
        return None
    return np.frombuffer(data, dtype="<u2").reshape(shape).astype(np.uint16)


def store(path: Path, key: str, table: np.ndarray) -> bool:
    """Write the table to path atomically (a temporary file in the same folder, then a rename).
    False when the folder cannot be written."""
    data = np.ascontiguousarray(table, dtype="<u2").tobytes()
    header = {"magic": MAGIC, "key": key, "shape": list(table.shape), "sha256": hashlib.sha256(data).hexdigest()}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write((json.dumps(header) + "\n").encode())
                f.write(data)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        return False
    return True


def load_or_build(segments_m: np.ndarray, bounds_m: tuple, max_m: float, cell_m: float, n_theta: int,
                  shape: tuple[int, int, int], build: Callable[[], np.ndarray],
                  builder: Callable) -> tuple[np.ndarray, str]:
    """The (nx, ny, n_theta) uint16 table from the cache, or built by build() and stored.
    builder is the function whose source enters the key. Returns (table, "hit" | "built" | "off")."""
    folder = cache_dir()
    if folder is None:
        return build(), "off"
    key = table_key(segments_m, bounds_m, max_m, cell_m, n_theta, builder)
    path = folder / f"{key}.u16"
    table = load(path, key, shape)
    if table is not None:
        return table, "hit"
    table = build()
    store(path, key, table)
    return table, "built"
