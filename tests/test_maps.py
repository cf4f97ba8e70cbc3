"""Tests of symexp_cli.maps: ROS semantics against ROS's own fixtures and real maps, formats, merge, fuzz."""

from __future__ import annotations

import filecmp
import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import BUNDLED_MAPS, FORMAT_SAMPLES, REPO, SHARED_MAPS, real_map_dirs
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from symexp_cli.errors import InputError
from symexp_cli.maps.images import parse_pnm
from symexp_cli.maps.map_files import load_map, load_npz, save_npz
from symexp_cli.maps.merge import coarsen, map_summary, merge_maps
from symexp_cli.maps.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyMap
from symexp_cli.maps.ros_yaml import (
    load_ros_grid,
    load_ros_map,
    read_ros_map_yaml,
    ros_occupancy_values,
    save_ros_map,
    ternary_from_ros,
)

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ----------------------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------------------


def bundled_map_dirs() -> list:
    """Every folder under ``maps/`` holding a map YAML and a SOURCE.txt: our arenas and the real maps."""
    dirs = sorted(d for d in BUNDLED_MAPS.iterdir()
                  if d.is_dir() and (d / "SOURCE.txt").exists() and list(d.glob("*.yaml")))
    return [pytest.param(d, id=d.name) for d in dirs]


def format_sample_dirs(keep) -> list:
    """The ROS format fixtures under ``tests/fixtures/format_samples`` whose SOURCE.txt satisfies ``keep``."""
    dirs = [d for d in sorted(FORMAT_SAMPLES.iterdir()) if d.is_dir() and keep((d / "SOURCE.txt").read_text())]
    return [pytest.param(d, id=d.name) for d in dirs]


def the_yaml(folder: Path) -> Path:
    """The folder's map: the YAML named after the folder (arena_rooms also ships partial.yaml), else its only one."""
    named = folder / f"{folder.name}.yaml"
    if named.exists():
        return named
    (yaml_path,) = folder.glob("*.yaml")
    return yaml_path


def stated_fractions(source: str) -> tuple[float, float, float]:
    """(occupied, free, unknown) as stated in a SOURCE.txt."""
    m = re.search(r"fractions?\s+occupied/free/unknown\)?:\s*([\d.]+)\s*/\s*([\d.]+)\s*/\s*([\d.]+)", source)
    assert m, "SOURCE.txt states no fractions"
    return tuple(float(v) for v in m.groups())


def expected_grid(source: str) -> np.ndarray | None:
    """The ``expected_grid:`` block of a SOURCE.txt: first line = data row 0 = bottom row, values 100/0/-1."""
    if "expected_grid:" not in source:
        return None
    rows = []
    for line in source.split("expected_grid:", 1)[1].splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if not re.fullmatch(r"-?\d+(\s+-?\d+)*", line):
            break
        rows.append([int(v) for v in line.split()])
    return np.array(rows, dtype=np.int8)


def write_yaml(folder: Path, img: str, name="map.yaml", **overrides) -> Path:
    """A ROS map YAML naming image ``img``; ``overrides`` replace keys (``...`` deletes one)."""
    doc = {
        "image": img,
        "resolution": 0.05,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    for key, value in overrides.items():
        if value is ...:
            doc.pop(key, None)
        else:
            doc[key] = value
    path = folder / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def pgm_p5(pixels: np.ndarray, maxval: int = 255, header_extra: bytes = b"") -> bytes:
    h, w = pixels.shape
    data = pixels.astype(">u2" if maxval > 255 else np.uint8).tobytes()
    return b"P5\n" + header_extra + f"{w} {h}\n{maxval}\n".encode() + data


def write_png(path: Path, rgb_or_rgba: np.ndarray) -> Path:
    """Write an RGB(A) array (RGB order) as PNG through OpenCV (which wants BGR order)."""
    import cv2

    img = rgb_or_rgba.copy()
    img[..., :3] = img[..., 2::-1]
    assert cv2.imwrite(str(path), img)
    return path


def assert_valid_grid(m: OccupancyMap, shape=None):
    assert m.occ.dtype == np.int8 and m.occ.ndim == 2
    assert set(np.unique(m.occ)) <= {-1, 0, 1}
    if shape is not None:
        assert m.shape == shape


# ----------------------------------------------------------------------------------------------------------------
# ROS's own fixtures
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("folder", format_sample_dirs(lambda source: "expected_grid:" in source))
@pytest.mark.parametrize("rule", ["ros1", "nav2"])
def test_format_samples_match_expected_grid(folder, rule):
    expected = expected_grid((folder / "SOURCE.txt").read_text())
    values, meta = load_ros_grid(the_yaml(folder), threshold_rule=rule)
    np.testing.assert_array_equal(values, expected)
    assert meta.origin[2] != 0.0
    m = load_ros_map(the_yaml(folder), threshold_rule=rule, ignore_yaw=True)
    np.testing.assert_array_equal(m.occ, ternary_from_ros(expected))
    assert m.origin == (meta.origin[0], meta.origin[1])


@pytest.mark.parametrize("folder", format_sample_dirs(lambda source: "yaw" in source))
def test_format_samples_with_yaw_are_refused(folder):
    assert read_ros_map_yaml(the_yaml(folder)).origin[2] != 0.0
    with pytest.raises(InputError, match=r"origin: origin yaw .* rad is not supported.*--ignore-yaw") as err:
        load_ros_map(the_yaml(folder))
    assert str(the_yaml(folder)) in str(err.value)


@pytest.mark.parametrize(
    "rule, published",
    [
        # grey -> published value; ros1: int(99 p) in between, p = 1.0 is not > 1.0; nav2: round(100 p), >=.
        ("ros1", {254: 0, 205: 19, 191: 24, 127: 49, 0: 99}),
        ("nav2", {254: 0, 205: 20, 191: 25, 127: 50, 0: 100}),
    ],
)
def test_scale_mode_fixture(format_samples_dir, rule, published):
    folder = format_samples_dir / "nav2_depot_speed_scale"
    from symexp_cli.maps.images import read_image

    meta = read_ros_map_yaml(the_yaml(folder))
    assert (meta.mode, meta.occupied_thresh, meta.free_thresh) == ("scale", 1.0, 0.0)
    pixels, maxval, _ = read_image(meta.image)
    values, _ = load_ros_grid(the_yaml(folder), threshold_rule=rule)
    flipped = pixels[::-1]
    assert set(np.unique(flipped)) == set(published)
    for grey, value in published.items():
        assert set(np.unique(values[flipped == grey])) == {value}
    m = load_ros_map(the_yaml(folder), threshold_rule=rule)
    np.testing.assert_array_equal(m.occ, ternary_from_ros(values))
    assert np.all(m.occ[flipped == 254] == FREE)


# ----------------------------------------------------------------------------------------------------------------
# Real maps and our arenas, all bundled
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("folder", bundled_map_dirs())
def test_bundled_map_loads_with_stated_fractions(folder):
    m = load_ros_map(the_yaml(folder))
    assert_valid_grid(m)
    f = m.fractions()
    occupied, free, unknown = stated_fractions((folder / "SOURCE.txt").read_text())
    assert abs(f["occupied"] - occupied) <= 0.001
    assert abs(f["free"] - free) <= 0.001
    assert abs(f["unknown"] - unknown) <= 0.001
    assert load_ros_map(the_yaml(folder), threshold_rule="nav2") == m


@pytest.mark.parametrize("folder", bundled_map_dirs())
def test_ros_round_trip_is_lossless(folder, tmp_path):
    m = load_ros_map(the_yaml(folder))
    out = tmp_path / "back.yaml"
    save_ros_map(m, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["back.pgm", "back.yaml"]
    for rule in ("ros1", "nav2"):
        back = load_ros_map(out, threshold_rule=rule)
        assert back == m and back.digest == m.digest
    pixels = parse_pnm((tmp_path / "back.pgm").read_bytes())[0]
    assert set(np.unique(pixels)) <= {0, 205, 254}


def test_nav2_depot_205_is_free_as_in_ros(bundled_maps_dir):
    folder = bundled_maps_dir / "nav2_depot"
    m = load_ros_map(folder / "depot.yaml")
    pixels, _ = parse_pnm((folder / "depot.pgm").read_bytes())
    assert np.count_nonzero(pixels == 205) > 0
    assert np.all(m.occ[pixels[::-1] == 205] == FREE)
    assert m.fractions()["unknown"] == 0.0


def test_aws_warehouse_005_trailing_comment_and_origin(bundled_maps_dir):
    m = load_ros_map(bundled_maps_dir / "aws_warehouse_005" / "map.yaml")
    assert m.origin == (-7.0, -10.5) and m.shape == (423, 286)


def test_willow_full_generated_yaml_with_comments(bundled_maps_dir):
    m = load_ros_map(bundled_maps_dir / "willow_full" / "willow-full-0.05.yaml")
    assert m.shape == (945, 1165) and m.resolution == 0.05


def test_bundled_copies_are_the_published_maps():
    """Every bundled real map's image has the size and sha1 its SOURCE.txt records from upstream; where
    ``../shared/maps`` sits beside the clone (CI), every map and format fixture there is bundled, byte for byte
    (a LICENSE.txt may be added)."""
    import hashlib

    bundled = {d.name: d for d in real_map_dirs()}
    for folder in bundled.values():
        record = re.search(r"^image: (\S+) .*?(\d+) bytes, sha1 ([0-9a-f]{40})", (folder / "SOURCE.txt").read_text(),
                           re.M)
        assert record, folder
        data = (folder / record.group(1)).read_bytes()
        assert (len(data), hashlib.sha1(data).hexdigest()) == (int(record.group(2)), record.group(3)), folder
    if not SHARED_MAPS.is_dir():
        return
    shared = {d.name: d for d in SHARED_MAPS.iterdir() if d.is_dir() and d.name != "_format_samples"}
    assert sorted(bundled) == sorted(shared)
    pairs = [(bundled[name], shared[name]) for name in shared]
    pairs += [(FORMAT_SAMPLES / d.name, d) for d in (SHARED_MAPS / "_format_samples").iterdir()]
    for ours, theirs in pairs:
        names = sorted(p.name for p in theirs.iterdir())
        assert sorted(p.name for p in ours.iterdir() if p.name != "LICENSE.txt") == names, ours
        _, mismatch, errors = filecmp.cmpfiles(ours, theirs, names, shallow=False)
        assert (mismatch, errors) == ([], []), ours


def test_image_is_flipped_row0_lowest_y(tmp_path):
    img = np.full((3, 4), 254, np.uint8)
    img[0, 0] = 0  # top-left pixel of the image = highest y, lowest x
    (tmp_path / "m.pgm").write_bytes(pgm_p5(img))
    m = load_ros_map(write_yaml(tmp_path, "m.pgm", origin=[1.0, 2.0, 0.0], resolution=0.5))
    assert m.occ[2, 0] == OCCUPIED and m.occ.sum() == 1
    assert m.value_at(1.1, 2.0 + 3 * 0.5 - 0.01) == OCCUPIED
    assert m.cell_of(1.1, 3.4) == (2, 0)


# ----------------------------------------------------------------------------------------------------------------
# Our arenas
# ----------------------------------------------------------------------------------------------------------------


def test_arena_blocks_is_exactly_the_benchmark(bundled_maps_dir):
    m = load_map(bundled_maps_dir / "arena_blocks" / "arena_blocks.yaml")
    assert m.shape == (120, 120) and m.resolution == 0.05 and m.origin == (0.0, 0.0)
    x, y = m.cell_centers()
    wall = (x < 0.1) | (x > 5.9) | (y < 0.1) | (y > 5.9)
    block1 = (x >= 1.5) & (x <= 2.0) & (y >= 0.0) & (y <= 4.0)
    block2 = (x >= 3.5) & (x <= 4.0) & (y >= 2.0) & (y <= 6.0)
    expected = np.where(wall | block1 | block2, OCCUPIED, FREE)
    np.testing.assert_array_equal(m.occ, expected)
    assert np.count_nonzero(block1) == 10 * 80 and np.count_nonzero(block2) == 10 * 80
    assert m.fractions()["unknown"] == 0.0


def test_arena_rooms_ring_of_unknown_and_doorways(bundled_maps_dir):
    m = load_map(bundled_maps_dir / "arena_rooms" / "arena_rooms.yaml")
    ring = np.ones(m.shape, bool)
    ring[1:-1, 1:-1] = False
    assert np.all(m.occ[ring] == UNKNOWN) and np.all(m.occ[~ring] != UNKNOWN)
    assert 4.9 <= m.width_m - 0.1 <= 5.1 and 3.9 <= m.height_m - 0.1 <= 4.1
    # doorways: 0.8 m of free cells across each partition wall
    doorway = np.arange(16) * 0.05 + 0.025
    row, col = m.cell_of(2.0, 1.4 + doorway)  # west partition wall x in [1.95, 2.05]
    assert np.all(m.occ[row, col] == FREE) and m.occ[m.cell_of(2.0, 1.3)] == OCCUPIED
    row, col = m.cell_of(3.3 + doorway, 2.0)  # east partition wall y in [1.95, 2.05]
    assert np.all(m.occ[row, col] == FREE) and m.occ[m.cell_of(3.2, 2.0)] == OCCUPIED


def test_arena_corridor_doorways_at_least_0_6_m(bundled_maps_dir):
    m = load_map(bundled_maps_dir / "arena_corridor" / "arena_corridor.yaml")
    assert m.shape == (80, 120)
    for wall_y in (1.35, 2.65):
        row = int(m.cell_of(0.0, wall_y)[0])
        line = m.occ[row] == FREE
        edges = np.flatnonzero(np.diff(np.r_[False, line, False].astype(int)))
        widths = (edges[1::2] - edges[0::2]) * m.resolution
        assert len(widths) >= 2 and widths.min() >= 0.6 - 1e-9


def test_make_arenas_is_deterministic(bundled_maps_dir):
    spec = importlib.util.spec_from_file_location("make_arenas", bundled_maps_dir / "make_arenas.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, make in module.ARENAS.items():
        m, _ = make()
        assert m == load_map(bundled_maps_dir / name / f"{name}.yaml")
        source = (bundled_maps_dir / name / "SOURCE.txt").read_text()
        assert "made for symexp" in source and "Apache-2.0" in source and m.digest in source


def test_bundled_maps_are_small(bundled_maps_dir):
    """The large-map benchmark's three maps make up most of it (2.3, 1.7 and 1.1 MB)."""
    sizes = [p.stat().st_size for p in bundled_maps_dir.rglob("*") if p.is_file()]
    assert sum(sizes) < 6_500_000 and max(sizes) < 2_400_000


def test_every_bundled_map_file_is_package_data(bundled_maps_dir):
    """An installed `symexp` has every map: each file under maps/*/ matches a package-data pattern."""
    line = re.search(r'^"symexp_cli\.bundled\.maps" = \[(.*)\]$', (REPO / "pyproject.toml").read_text(), re.M)
    suffixes = {pattern.strip(' "').removeprefix("**/*") for pattern in line.group(1).split(",")}
    for path in bundled_maps_dir.glob("*/**/*"):
        assert path.is_dir() or path.suffix in suffixes, path


# ----------------------------------------------------------------------------------------------------------------
# Images: PGM variants, PNG, negate, thresholds, modes
# ----------------------------------------------------------------------------------------------------------------


GREYS = np.array([[0, 100, 205], [254, 255, 50]], dtype=np.uint8)
GREYS_TERNARY_BOTTOM_UP = np.array([[FREE, OCCUPIED, OCCUPIED], [OCCUPIED, OCCUPIED, UNKNOWN]], np.int8)[::-1]


def test_grey_classes(tmp_path):
    (tmp_path / "g.pgm").write_bytes(pgm_p5(GREYS))
    m = load_ros_map(write_yaml(tmp_path, "g.pgm"))
    # p = (255 - v)/255: 0 -> 1.0 occ, 100 -> 0.61 unknown, 205 -> 0.196 unknown (0.19608 > 0.196), 254 free
    expected = np.array([[OCCUPIED, UNKNOWN, UNKNOWN], [FREE, FREE, OCCUPIED]], np.int8)[::-1]
    np.testing.assert_array_equal(m.occ, expected)


def test_negate(tmp_path):
    (tmp_path / "g.pgm").write_bytes(pgm_p5(GREYS))
    m = load_ros_map(write_yaml(tmp_path, "g.pgm", negate=1))
    # p = v/255: 0 free, 100 -> 0.39 unknown, 205 -> 0.80 occ, 254/255 occ, 50 -> 0.196 unknown
    expected = np.array([[FREE, UNKNOWN, OCCUPIED], [OCCUPIED, OCCUPIED, UNKNOWN]], np.int8)[::-1]
    np.testing.assert_array_equal(m.occ, expected)
    assert load_ros_map(write_yaml(tmp_path, "g.pgm", negate=True)) == m


def test_p2_plain_pgm_with_comments(tmp_path):
    text = b"P2\n# made by hand\n3 # width\n2\n# maxval next\n255\n0 100 205\n# a comment in the raster\n254 255 50\n"
    (tmp_path / "g.pgm").write_bytes(text)
    p5 = tmp_path / "h.pgm"
    p5.write_bytes(pgm_p5(GREYS))
    assert load_ros_map(write_yaml(tmp_path, "g.pgm")) == load_ros_map(write_yaml(tmp_path, "h.pgm", name="h.yaml"))


def test_header_comments_and_whitespace():
    pixels, maxval = parse_pnm(b"P5#c1\n#c2\r\n 2\t#c3\n1\n\n255#c4 after maxval\n\x00\x7f")
    assert maxval == 255 and pixels.tolist() == [[0, 127]]
    # exactly one whitespace byte after maxval: the second newline is pixel data (value 10)
    pixels, _ = parse_pnm(b"P5 2 1 255\n\n\x05")
    assert pixels.tolist() == [[10, 5]]


def test_p5_16bit_big_endian(tmp_path):
    img = np.array([[0, 65535], [40000, 1000]], dtype=np.uint16)
    data = pgm_p5(img, maxval=65535)
    pixels, maxval = parse_pnm(data)
    assert maxval == 65535 and pixels.dtype == np.uint16 and pixels.tolist() == img.tolist()
    (tmp_path / "w.pgm").write_bytes(data)
    m = load_ros_map(write_yaml(tmp_path, "w.pgm"))
    # p = (65535 - v)/65535: 0 -> 1 occ, 65535 -> 0 free, 40000 -> 0.39 unknown, 1000 -> 0.985 occ
    np.testing.assert_array_equal(m.occ, np.array([[OCCUPIED, FREE], [UNKNOWN, OCCUPIED]], np.int8)[::-1])


def test_maxval_is_honoured(tmp_path):
    img = np.array([[0, 15, 7, 14]], dtype=np.uint8)
    (tmp_path / "m15.pgm").write_bytes(pgm_p5(img, maxval=15))
    m = load_ros_map(write_yaml(tmp_path, "m15.pgm"))
    # p = (15 - v)/15: 0 -> 1 occ, 15 -> 0 free, 7 -> 0.53 unknown, 14 -> 0.067 free (OpenCV would read 14/255)
    np.testing.assert_array_equal(m.occ, [[OCCUPIED, FREE, UNKNOWN, FREE]])
    assert load_ros_map(write_yaml(tmp_path, "m15.pgm"), threshold_rule="nav2") == m


def test_p2_16bit_and_values_above_maxval():
    pixels, maxval = parse_pnm(b"P2 2 1 1000 999 1000")
    assert maxval == 1000 and pixels.dtype == np.uint16 and pixels.tolist() == [[999, 1000]]
    with pytest.raises(InputError, match="exceeds maxval 1000"):
        parse_pnm(b"P2 2 1 1000 999 1001")
    with pytest.raises(InputError, match="exceeds maxval 15"):
        parse_pnm(b"P5 2 1 15\n\x0f\x10")


@pytest.mark.parametrize(
    "data, message",
    [
        (b"P5\n4 4\n255\n" + bytes(15), "truncated image"),
        (b"P5\n4 4\n65535\n" + bytes(31), "truncated image"),
        (b"P2 2 2 255 1 2 3", "truncated image"),
        (b"P5\n4 4\n", "truncated image"),
        (b"P5\n4", "truncated image header"),
        (b"P5\n4 4\n0\n" + bytes(16), "maxval 0 outside"),
        (b"P5\n4 4\n70000\n" + bytes(32), "maxval 70000 outside"),
        (b"P5\n0 4\n255\n", "no pixels"),
        (b"P5\nx 4\n255\n", "width is not a number"),
        (b"P5\n4 4 -3\n", "maxval is not a number"),
        (b"P2 1 1 255 abc", "non-numeric sample"),
        (b"P7\n", "not a PGM"),
        (b"P54 4 255\n", "no whitespace after the magic"),
    ],
)
def test_bad_pnm(data, message):
    with pytest.raises(InputError, match=message):
        parse_pnm(data, "x.pgm")


def test_truncated_map_image_names_the_image(tmp_path):
    (tmp_path / "t.pgm").write_bytes(b"P5\n10 10\n255\n" + bytes(50))
    with pytest.raises(InputError, match=r"t\.pgm: truncated image"):
        load_ros_map(write_yaml(tmp_path, "t.pgm"))


def test_rgb_png_channels_averaged(tmp_path):
    rgb = np.zeros((1, 4, 3), np.uint8)
    rgb[0, 0] = (255, 255, 255)  # free
    rgb[0, 1] = (255, 0, 0)  # avg 85 -> p 0.667 -> occupied
    rgb[0, 2] = (255, 255, 0)  # avg 170 -> p 0.333 -> unknown
    rgb[0, 3] = (0, 255, 255)  # same average
    write_png(tmp_path / "c.png", rgb)
    m = load_ros_map(write_yaml(tmp_path, "c.png"))
    np.testing.assert_array_equal(m.occ, [[FREE, OCCUPIED, UNKNOWN, UNKNOWN]])


def test_rgb_scale_mode_ros1_reads_blue_as_alpha(tmp_path):
    rgb = np.array([[[200, 200, 0], [0, 200, 200]]], np.uint8)  # same average 133.3, p = 0.477
    write_png(tmp_path / "c.png", rgb)
    path = write_yaml(tmp_path, "c.png", mode="scale", occupied_thresh=0.9, free_thresh=0.1)
    values, _ = load_ros_grid(path, threshold_rule="ros1")
    ratio = ((255 - 400 / 3) / 255 - 0.1) / 0.8
    assert values.tolist() == [[-1, int(99 * ratio)]]  # ROS1 takes the last byte (blue) as alpha
    values, _ = load_ros_grid(path, threshold_rule="nav2")
    assert values[0, 0] == values[0, 1] > 0


def test_rgba_png_alpha(tmp_path):
    rgba = np.zeros((1, 4, 4), np.uint8)
    rgba[0, 0] = (255, 255, 255, 255)  # opaque white: free
    rgba[0, 1] = (0, 0, 0, 255)  # opaque black: avg with alpha 63.75 -> p 0.75 -> occupied
    rgba[0, 2] = (255, 255, 255, 0)  # transparent white
    rgba[0, 3] = (0, 0, 0, 0)  # transparent black
    write_png(tmp_path / "a.png", rgba)
    trinary = write_yaml(tmp_path, "a.png")
    # ros1 trinary: alpha averaged in: (765 + 0)/4 = 191.25 -> p 0.25 unknown; black: p 1 occupied
    assert load_ros_map(trinary).occ.tolist() == [[FREE, OCCUPIED, UNKNOWN, OCCUPIED]]
    # nav2: any alpha < 255 is unknown
    assert load_ros_map(trinary, threshold_rule="nav2").occ.tolist() == [[FREE, OCCUPIED, UNKNOWN, UNKNOWN]]
    scale = write_yaml(tmp_path, "a.png", name="s.yaml", mode="scale")
    # ros1 scale: colour only, thresholds before alpha: transparent white is free, transparent black occupied
    assert load_ros_grid(scale)[0].tolist() == [[0, 100, 0, 100]]
    assert load_ros_grid(scale, threshold_rule="nav2")[0].tolist() == [[0, 100, -1, -1]]


def test_grey_alpha_and_16bit_png(tmp_path):
    import cv2

    grey16 = np.array([[0, 65535, 30000]], np.uint16)
    assert cv2.imwrite(str(tmp_path / "g16.png"), grey16)
    m = load_ros_map(write_yaml(tmp_path, "g16.png"))
    assert m.occ.tolist() == [[OCCUPIED, FREE, UNKNOWN]]


def test_thresholds_exactly_at_the_boundary(tmp_path):
    # maxval 4: v = 2 gives p = 0.5 exactly, v = 3 gives p = 0.25 exactly (in float64, as ROS1 computes)
    (tmp_path / "q.pgm").write_bytes(pgm_p5(np.array([[2, 3, 0, 4]], np.uint8), maxval=4))
    m = load_ros_map(write_yaml(tmp_path, "q.pgm", occupied_thresh=0.5, free_thresh=0.25))
    assert m.occ.tolist() == [[UNKNOWN, UNKNOWN, OCCUPIED, FREE]]  # strict: at a threshold is unknown
    # 8-bit: v = 204 gives p = 51/255 = 0.2 exactly in float64
    (tmp_path / "e.pgm").write_bytes(pgm_p5(np.array([[204, 203]], np.uint8)))
    m = load_ros_map(write_yaml(tmp_path, "e.pgm", name="e.yaml", occupied_thresh=0.2, free_thresh=0.1))
    assert m.occ.tolist() == [[UNKNOWN, OCCUPIED]]
    # p = 1.0 and p = 0.0 against thresholds 1.0 and 0.0: ros1 strict -> unknown, nav2 inclusive -> classes
    (tmp_path / "b.pgm").write_bytes(pgm_p5(np.array([[0, 255]], np.uint8)))
    path = write_yaml(tmp_path, "b.pgm", name="b.yaml", occupied_thresh=1.0, free_thresh=0.0)
    assert load_ros_map(path, threshold_rule="ros1").occ.tolist() == [[UNKNOWN, UNKNOWN]]
    assert load_ros_map(path, threshold_rule="nav2").occ.tolist() == [[OCCUPIED, FREE]]


def test_raw_mode(tmp_path):
    img = np.array([[0, 100, 50, 255, 101, 200]], np.uint8)
    (tmp_path / "r.pgm").write_bytes(pgm_p5(img))
    path = write_yaml(tmp_path, "r.pgm", mode="raw")
    ros1, _ = load_ros_grid(path)
    assert ros1.tolist() == [[0, 100, 50, -1, 101, 200 - 256]]  # ROS1 stores the byte into int8
    nav2, _ = load_ros_grid(path, threshold_rule="nav2")
    assert nav2.tolist() == [[0, 100, 50, -1, -1, -1]]
    assert load_ros_map(path).occ.tolist() == [[FREE, OCCUPIED, UNKNOWN, UNKNOWN, UNKNOWN, UNKNOWN]]
    negated = write_yaml(tmp_path, "r.pgm", name="n.yaml", mode="raw", negate=1)
    assert load_ros_grid(negated)[0][0, :2].tolist() == [-1, 155 - 256]  # ROS1 negates raw values
    assert load_ros_grid(negated, threshold_rule="nav2")[0][0, :2].tolist() == [0, 100]  # nav2 does not


def test_ros_occupancy_values_is_flipped():
    pixels = np.array([[0], [255]], np.uint8)
    assert ros_occupancy_values(pixels, 255).tolist() == [[0], [100]]


# ----------------------------------------------------------------------------------------------------------------
# YAML validation
# ----------------------------------------------------------------------------------------------------------------


@pytest.fixture
def good_image(tmp_path):
    (tmp_path / "g.pgm").write_bytes(pgm_p5(GREYS))
    return tmp_path


@pytest.mark.parametrize(
    "overrides, key, message",
    [
        ({"image": ...}, "image", "missing key"),
        ({"resolution": ...}, "resolution", "missing key"),
        ({"origin": ...}, "origin", "missing key"),
        ({"negate": ...}, "negate", "missing key"),
        ({"occupied_thresh": ...}, "occupied_thresh", "missing key"),
        ({"free_thresh": ...}, "free_thresh", "missing key"),
        ({"image": "nope.pgm"}, "image", "not found"),
        ({"image": 12}, "image", "expected an image file name"),
        ({"image": ""}, "image", "expected an image file name"),
        ({"resolution": 0}, "resolution", "must be > 0"),
        ({"resolution": -0.05}, "resolution", "must be > 0"),
        ({"resolution": "abc"}, "resolution", "expected a number"),
        ({"resolution": True}, "resolution", "expected a number"),
        ({"resolution": float("nan")}, "resolution", "finite"),
        ({"origin": [0, 0]}, "origin", r"expected \[x, y, yaw\]"),
        ({"origin": "0 0 0"}, "origin", r"expected \[x, y, yaw\]"),
        ({"origin": [0, "x", 0]}, "origin", "expected a number"),
        ({"origin": [0, 0, 0.5]}, "origin", "yaw 0.5 rad is not supported"),
        ({"negate": 2}, "negate", "expected 0, 1"),
        ({"negate": "maybe"}, "negate", "expected 0, 1"),
        ({"occupied_thresh": 1.5}, "occupied_thresh", r"must lie in \[0, 1\]"),
        ({"free_thresh": -0.1}, "free_thresh", r"must lie in \[0, 1\]"),
        ({"free_thresh": 0.65}, "free_thresh", "must be smaller than occupied_thresh"),
        ({"free_thresh": 0.7}, "free_thresh", "must be smaller than occupied_thresh"),
        ({"mode": "Trinary"}, "mode", "unknown mode"),
        ({"mode": "fancy"}, "mode", "unknown mode"),
        ({"mode": 3}, "mode", "unknown mode"),
        ({"mode": None}, "mode", "empty value"),
    ],
)
def test_bad_yaml_values(good_image, overrides, key, message):
    path = write_yaml(good_image, "g.pgm", **overrides)
    with pytest.raises(InputError) as err:
        load_ros_map(path)
    text = str(err.value)
    assert text.startswith(f"{path}: {key}: "), text
    assert re.search(message, text), text
    assert "\n" not in text


def test_yaml_that_is_not_a_mapping_or_not_yaml(tmp_path):
    for text in ("- a\n- b\n", "image: [unclosed\n", "", "date: 2001-13-45\n"):
        path = tmp_path / "x.yaml"
        path.write_text(text)
        with pytest.raises(InputError, match=re.escape(str(path))):
            load_ros_map(path)


def test_yaml_numbers_as_text_are_read_like_yaml_cpp(good_image):
    path = write_yaml(good_image, "g.pgm", resolution="5e-02", origin=["1", 2, "-0.0"])
    m = load_ros_map(path)
    assert m.resolution == 0.05 and m.origin == (1.0, 2.0)


def test_image_path_absolute_and_relative(good_image, tmp_path):
    sub = tmp_path / "sub"
    sub.mkdir()
    relative = load_ros_map(write_yaml(sub, "../g.pgm"))
    absolute = load_ros_map(write_yaml(sub, str(good_image / "g.pgm"), name="abs.yaml"))
    assert relative == absolute


def test_load_map_dispatch(tmp_path, good_image):
    with pytest.raises(InputError, match="file not found"):
        load_map(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="file not found"):
        load_map(tmp_path / "missing.npz")
    (tmp_path / "m.txt").write_text("hello")
    with pytest.raises(InputError, match="unknown map format"):
        load_map(tmp_path / "m.txt")
    m = load_map(write_yaml(good_image, "g.pgm", name="g.YML"))
    save_npz(m, tmp_path / "m.npz")
    assert load_map(tmp_path / "m.npz", threshold_rule="nav2", ignore_yaw=True) == m


# ----------------------------------------------------------------------------------------------------------------
# map.npz
# ----------------------------------------------------------------------------------------------------------------


def test_npz_round_trip_and_plain_numpy(tmp_path):
    m = OccupancyMap(np.array([[0, 1, -1], [1, 0, 0]]), 0.1, (-1.5, 2.25))
    save_npz(m, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz", allow_pickle=False) as data:
        assert set(data.files) == {"occ", "resolution", "origin", "digest"}
        assert data["occ"].dtype == np.int8 and str(data["digest"]) == m.digest
    assert load_npz(tmp_path / "m.npz") == m


def test_npz_digest_is_verified(tmp_path):
    m = OccupancyMap(np.zeros((3, 3), np.int8), 0.1, (0.0, 0.0))
    occ = m.occ.copy()
    occ[1, 1] = 1
    np.savez(tmp_path / "edited.npz", occ=occ, resolution=0.1, origin=np.zeros(2), digest=np.array(m.digest))
    with pytest.raises(InputError, match=r"edited\.npz: digest: digest mismatch"):
        load_npz(tmp_path / "edited.npz")
    np.savez(tmp_path / "partial.npz", occ=occ, resolution=0.1, origin=np.zeros(2))
    with pytest.raises(InputError, match="digest: missing array"):
        load_npz(tmp_path / "partial.npz")
    np.savez(tmp_path / "bad.npz", occ=occ * 5, resolution=0.1, origin=np.zeros(2), digest=np.array(m.digest))
    with pytest.raises(InputError, match="occ: grid values"):
        load_npz(tmp_path / "bad.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a readable"):
        load_npz(tmp_path / "junk.npz")


def test_digest_recipe():
    import hashlib
    import struct

    occ = np.array([[0, 1], [-1, 0], [1, 1]], np.int8)
    m = OccupancyMap(occ, 0.05, (1.0, -2.0))
    h = hashlib.sha256(b"symexp-map-v1\0" + occ.tobytes() + struct.pack("<qqddd", 3, 2, 0.05, 1.0, -2.0))
    assert m.digest == h.hexdigest()
    assert OccupancyMap(occ, 0.05, (1.0, -2.0 + 1e-12)).digest != m.digest
    assert OccupancyMap(occ.reshape(2, 3), 0.05, (1.0, -2.0)).digest != m.digest


def test_occupancy_map_is_immutable_and_validated():
    source = np.zeros((2, 2), np.int8)
    m = OccupancyMap(source, 1, (0, 0))
    source[0, 0] = 1
    assert m.occ[0, 0] == 0
    with pytest.raises(ValueError):
        m.occ[0, 0] = 1
    assert OccupancyMap(np.array([[0.0, -1.0, 1.0]]), 1, (0, 0)).occ.dtype == np.int8
    for bad in (np.zeros((0, 3)), np.zeros(3), np.full((2, 2), 2), np.full((2, 2), 0.5), np.zeros((2, 2), bool)):
        with pytest.raises(InputError):
            OccupancyMap(bad, 1.0, (0, 0))
    with pytest.raises(InputError):
        OccupancyMap(np.zeros((2, 2)), 0.0, (0, 0))
    assert isinstance(m.resolution, float) and m.origin == (0.0, 0.0)


def test_geometry_helpers():
    m = OccupancyMap(np.zeros((4, 6), np.int8), 0.5, (-1.0, 2.0))
    assert m.shape == (4, 6) and m.width_m == 3.0 and m.height_m == 2.0
    assert m.extent == (-1.0, 2.0, 2.0, 4.0)
    row, col = m.cell_of(np.array([-1.0, -0.51, 1.99, 2.0]), np.array([2.0, 2.49, 3.99, 1.99]))
    assert row.tolist() == [0, 0, 3, -1] and col.tolist() == [0, 0, 5, 6]
    assert m.in_bounds(row, col).tolist() == [True, True, True, False]
    assert m.cell_center(0, 0) == (-0.75, 2.25)
    x, y = m.cell_centers()
    assert x.shape == (4, 6) and x[0, 5] == 1.75 and y[3, 0] == 3.75
    assert m.value_at(100.0, 100.0) == UNKNOWN and m.value_at(0.0, 3.0) == FREE


def test_map_summary():
    m = OccupancyMap(np.array([[0, 0, 1, -1]]), 0.25, (0.0, 1.0))
    s = map_summary(m)
    assert (s["rows"], s["cols"], s["width_m"], s["height_m"]) == (1, 4, 1.0, 0.25)
    assert (s["free_fraction"], s["occupied_fraction"], s["unknown_fraction"]) == (0.5, 0.25, 0.25)
    assert s["origin"] == [0.0, 1.0] and s["digest"] == m.digest and s["resolution"] == 0.25


# ----------------------------------------------------------------------------------------------------------------
# merge
# ----------------------------------------------------------------------------------------------------------------


def test_merge_rule_every_pair():
    values = [UNKNOWN, FREE, OCCUPIED]
    a = OccupancyMap(np.array([[v for v in values for _ in values]]), 0.05, (0.0, 0.0))
    b = OccupancyMap(np.array([[w for _ in values for w in values]]), 0.05, (0.0, 0.0))
    merged = merge_maps([a, b]).occ.tolist()[0]
    for (v, w), got in zip([(v, w) for v in values for w in values], merged):
        want = OCCUPIED if OCCUPIED in (v, w) else FREE if FREE in (v, w) else UNKNOWN
        assert got == want
    assert merge_maps([a]) == a


def test_merge_three_maps():
    maps = [
        OccupancyMap(np.array([[-1, -1, 0, 1]]), 1.0, (0, 0)),
        OccupancyMap(np.array([[-1, 0, -1, 0]]), 1.0, (0, 0)),
        OccupancyMap(np.array([[-1, -1, -1, 0]]), 1.0, (0, 0)),
    ]
    assert merge_maps(maps).occ.tolist() == [[-1, 0, 0, 1]]


def test_merge_mismatch_names_the_map():
    a = OccupancyMap(np.zeros((2, 2), np.int8), 0.05, (0.0, 0.0))
    with pytest.raises(InputError, match=r"^b\.npz: shape \(2, 3\) differs from map 1 \(a\.npz\)"):
        merge_maps([a, OccupancyMap(np.zeros((2, 3), np.int8), 0.05, (0.0, 0.0))], names=["a.npz", "b.npz"])
    with pytest.raises(InputError, match=r"map 3: resolution 0\.1 differs"):
        merge_maps([a, a, OccupancyMap(np.zeros((2, 2), np.int8), 0.1, (0.0, 0.0))])
    with pytest.raises(InputError, match=r"map 2: origin .* differs"):
        merge_maps([a, OccupancyMap(np.zeros((2, 2), np.int8), 0.05, (0.0, 0.05))])
    with pytest.raises(InputError, match="no maps"):
        merge_maps([])


# ----------------------------------------------------------------------------------------------------------------
# fuzz: only InputError, and any grid returned is valid
# ----------------------------------------------------------------------------------------------------------------


def check_pnm(data: bytes):
    try:
        pixels, maxval = parse_pnm(data, "fuzz.pgm")
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert 1 <= maxval <= 65535 and pixels.ndim in (2, 3) and pixels.size > 0
    assert int(pixels.max()) <= maxval
    values = ros_occupancy_values(pixels, maxval)
    assert values.shape == pixels.shape[:2] and set(np.unique(ternary_from_ros(values))) <= {-1, 0, 1}


@FUZZ
@given(st.binary(max_size=200))
def test_fuzz_pnm_random_bytes(data):
    check_pnm(data)
    check_pnm(b"P5" + data)
    check_pnm(b"P2 " + data)


_header_token = st.one_of(
    st.integers(-3, 70000).map(str),
    st.sampled_from(["", " ", "\n", "\r\n", "#c\n", "#", "\t", "x", "0", "65535", "256", "1e3"]),
)


@FUZZ
@given(
    magic=st.sampled_from([b"P2", b"P5", b"P3", b"P6", b"P1", b"P5x"]),
    tokens=st.lists(_header_token, min_size=0, max_size=8),
    seps=st.lists(st.sampled_from([" ", "\n", "\t", "#comment\n", "", "\r"]), min_size=8, max_size=8),
    body=st.binary(max_size=64),
    ascii_body=st.lists(st.integers(0, 70000), max_size=20),
)
def test_fuzz_pnm_mutated_headers(magic, tokens, seps, body, ascii_body):
    header = "".join(sep + tok for sep, tok in zip(seps, tokens)).encode()
    check_pnm(magic + header + b"\n" + body)
    check_pnm(magic + header + b"\n" + " ".join(map(str, ascii_body)).encode())


_yaml_value = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.one_of(st.floats(-10, 10), st.text(max_size=3), st.integers(-2, 2)), max_size=4),
    st.sampled_from(["trinary", "scale", "raw", "g.pgm", "missing.pgm", "/", ".", "0.05", "1e-05", "\x00"]),
)



@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "g.pgm").write_bytes(pgm_p5(GREYS))
    return folder


def check_yaml_file(path: Path, **kw):
    try:
        m = load_ros_map(path, **kw)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert_valid_grid(m, shape=(2, 3))


@FUZZ
@given(
    mutations=st.dictionaries(
        st.sampled_from(["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"]),
        _yaml_value,
        max_size=4,
    ),
    drop=st.lists(st.sampled_from(["image", "resolution", "origin", "negate", "mode"]), max_size=2),
    rule=st.sampled_from(["ros1", "nav2"]),
    ignore_yaw=st.booleans(),
)
def test_fuzz_yaml_mutated_values(fuzz_dir, mutations, drop, rule, ignore_yaw):
    overrides = dict(mutations)
    for key in drop:
        overrides[key] = ...
    path = write_yaml(fuzz_dir, "g.pgm", name="m.yaml", **overrides)
    check_yaml_file(path, threshold_rule=rule, ignore_yaw=ignore_yaw)


@FUZZ
@given(st.text(max_size=200))
def test_fuzz_yaml_random_text(fuzz_dir, text):
    path = fuzz_dir / "t.yaml"
    path.write_text("image: g.pgm\n" + text, encoding="utf-8")
    check_yaml_file(path)
    path.write_text(text, encoding="utf-8")
    check_yaml_file(path)


@FUZZ
@given(st.binary(max_size=300), st.sampled_from(["f.png", "f.pgm", "f.bmp"]))
def test_fuzz_image_file_bytes(fuzz_dir, data, name):
    (fuzz_dir / name).write_bytes(data)
    path = write_yaml(fuzz_dir, name, name="img.yaml")
    try:
        m = load_ros_map(path)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert_valid_grid(m)


@FUZZ
@given(st.integers(1, 4), st.integers(1, 13), st.integers(1, 13), st.integers(0, 2 ** 32 - 1))
def test_coarsening_never_frees_a_cell(factor, rows, cols, seed):
    """``coarsen`` is conservative, checked cell by cell against the fine blocks: a coarse cell is free only
    if its whole block is free, occupied if the block holds an occupied cell, unknown only if it holds an
    unknown cell; partial blocks at the top and right are dropped, the origin stays, and the factor is at
    most the map's smaller side."""
    rng = np.random.default_rng(seed)
    fine = OccupancyMap(rng.choice(np.array([FREE, FREE, FREE, OCCUPIED, UNKNOWN], np.int8), (rows, cols)), 0.05,
                        (1.5, -2.0))
    coarse = coarsen(fine, factor)
    factor = min(factor, rows, cols)
    assert coarse.shape == (rows // factor, cols // factor)
    assert coarse.origin == fine.origin and coarse.resolution == pytest.approx(0.05 * factor)
    for r in range(coarse.shape[0]):
        for c in range(coarse.shape[1]):
            block = fine.occ[r * factor:(r + 1) * factor, c * factor:(c + 1) * factor]
            value = coarse.occ[r, c]
            if value == FREE:
                assert (block == FREE).all()
            elif value == OCCUPIED:
                assert (block == OCCUPIED).any()
            else:
                assert (block == UNKNOWN).any() and not (block == OCCUPIED).any()
