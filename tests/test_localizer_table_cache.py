"""The range table's disk cache: a kept table is read back instead of rebuilt, a stale, truncated or
corrupt file is rebuilt and replaced, never trusted, and the cache can be turned off.

    +----------+     a 1 x 1 m box room, 2 cm cells, 90 angles (a 160 kB table)
    |          |
    +----------+
"""
import json

import numpy as np
import pytest

from localizer import table_cache
from localizer.sensor_model import RangeTable

BOX = np.array([[0, 0, 1, 0], [1, 0, 1, 1], [1, 1, 0, 1], [0, 1, 0, 0]], dtype=np.float64)
BOUNDS = (0.0, 0.0, 1.0, 1.0)


def table(max_m: float = 2.0) -> RangeTable:
    return RangeTable(BOX, BOUNDS, max_m=max_m, cell_m=0.02, n_theta=90, disk_cache=True)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SIMROB_CACHE_DIR", str(tmp_path))
    return tmp_path / "range_tables"


def only_file(folder):
    files = sorted(folder.iterdir())
    assert len(files) == 1, files               # no temporary file left behind
    return files[0]


def rewrite(path, header: dict, data: bytes) -> None:
    path.write_bytes((json.dumps(header) + "\n").encode() + data)


def test_a_kept_table_is_read_back_not_rebuilt(cache):
    exact = RangeTable(BOX, BOUNDS, max_m=2.0, cell_m=0.02, n_theta=90)
    first = table()
    assert first.cache_status == "built" and np.array_equal(first.table, exact.table)
    path = only_file(cache)
    # doctor the kept table consistently (valid checksum): what comes back is the file's content
    header, data = path.read_bytes().split(b"\n", 1)
    header = json.loads(header)
    doctored = exact.table.copy()
    doctored[3, 4, 5] = 1234
    raw = doctored.astype("<u2").tobytes()
    header["sha256"] = table_cache.hashlib.sha256(raw).hexdigest()
    rewrite(path, header, raw)
    second = table()
    assert second.cache_status == "hit"
    assert second.table[3, 4, 5] == 1234 and exact.table[3, 4, 5] != 1234
    assert second.lookup(np.array([0.07]), np.array([0.09]), np.array([5 * 2 * np.pi / 90]))[0] == 1.234


def test_another_map_or_resolution_is_another_key(cache):
    table()
    other = table(max_m=1.0)
    assert other.cache_status == "built" and len(list(cache.iterdir())) == 2
    assert other.table.max() == 1000 and table().table.max() > 1000


def test_a_stale_file_is_rebuilt_and_replaced(cache):
    exact = table().table.copy()
    path = only_file(cache)
    header, data = path.read_bytes().split(b"\n", 1)
    header = json.loads(header)
    stale = np.zeros_like(exact).tobytes()
    rewrite(path, {**header, "key": "0" * 64, "sha256": table_cache.hashlib.sha256(stale).hexdigest()}, stale)
    again = table()
    assert again.cache_status == "built" and np.array_equal(again.table, exact)
    assert json.loads(path.read_bytes().split(b"\n", 1)[0])["key"] == header["key"]
    assert table().cache_status == "hit"


@pytest.mark.parametrize("damage", ["flipped byte", "truncated", "garbage header", "empty"])
def test_a_corrupt_file_is_rebuilt_never_trusted(cache, damage):
    exact = table().table.copy()
    path = only_file(cache)
    raw = bytearray(path.read_bytes())
    if damage == "flipped byte":
        raw[-100] ^= 0x40
    elif damage == "truncated":
        raw = raw[:-2]
    elif damage == "garbage header":
        raw[:10] = b"\xff" * 10
    else:
        raw = bytearray()
    path.write_bytes(bytes(raw))
    again = table()
    assert again.cache_status == "built" and np.array_equal(again.table, exact)
    assert table().cache_status == "hit"


def test_the_cache_can_be_off_and_an_unwritable_folder_only_costs_the_build(tmp_path, monkeypatch):
    exact = RangeTable(BOX, BOUNDS, max_m=2.0, cell_m=0.02, n_theta=90).table
    monkeypatch.setenv("SIMROB_CACHE_DIR", "")
    off = table()
    assert off.cache_status == "off" and np.array_equal(off.table, exact)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("SIMROB_CACHE_DIR", str(blocker))
    unkept = table()
    assert np.array_equal(unkept.table, exact) and blocker.read_text() == "not a folder"


def test_the_default_folder_is_under_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("SIMROB_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert table_cache.cache_dir() == tmp_path / "simrob" / "range_tables"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert table_cache.cache_dir() == tmp_path / "home" / ".cache" / "simrob" / "range_tables"
