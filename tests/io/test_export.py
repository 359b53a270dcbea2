"""map_server read/write against nav2's own maps, RViz colours, NPY/JSON snapshots, clouds."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereoviz.errors import ConfigError
from stereoviz.io import export
from stereoviz.io.export import (
    colorize_costmap,
    costmap_palette,
    export_snapshot,
    read_map_server,
    rviz_costmap_palette,
    write_cloud_pcd,
    write_cloud_ply,
    write_costmap_json,
    write_costmap_npy,
    write_costmap_png,
    write_map_server,
    write_occupancy_map,
)
from stereoviz.pipeline.costmap import GridSpec, to_occupancy_grid
from stereoviz.pipeline.inflation import InflationParams, inflate

ALL_COSTS = np.arange(256, dtype=np.uint8).reshape(16, 16)
GRID16 = GridSpec(0.05, 16, 16, -3.25, 1.5, "map")


def write_yaml(path: Path, image_file, **fields) -> Path:
    doc = {
        "image": str(image_file),
        "resolution": 0.1,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(fields)
    lines = [f"{k}: {json.dumps(v)}" for k, v in doc.items() if v is not None]
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------------------------
# nav2's maps
# --------------------------------------------------------------------------------------------


def test_testmap_loads_to_nav2_expected_grid(shared_data):
    maps = shared_data / "nav2_maps"
    expected = json.loads((maps / "testmap.expected_occupancy.json").read_text())
    m = read_map_server(maps / "testmap.yaml")
    assert m.data.dtype == np.int8
    assert m.data.tolist() == expected["data"]
    assert (m.grid.width, m.grid.height) == (expected["width"], expected["height"])
    assert (m.grid.resolution, m.grid.origin_x, m.grid.origin_y, m.yaw) == (0.1, 2.0, 3.0, 1.0)
    assert m.mode == "trinary" and not m.negate


@pytest.mark.parametrize("image", ["testmap.pgm", "testmap.bmp"])
def test_testmap_pgm_and_bmp_give_the_same_grid(shared_data, tmp_path, image):
    maps = shared_data / "nav2_maps"
    expected = json.loads((maps / "testmap.expected_occupancy.json").read_text())
    y = write_yaml(tmp_path / "m.yaml", maps / image, mode="trinary")
    assert read_map_server(y).data.tolist() == expected["data"]


def test_tb3_sandbox_grey_205_is_unknown(shared_data):
    maps = shared_data / "nav2_maps"
    m = read_map_server(maps / "tb3_sandbox.yaml")
    img = cv2.imread(str(maps / "tb3_sandbox.pgm"), cv2.IMREAD_UNCHANGED)[::-1]
    # 1 - 205/255 = 0.19608 > free_thresh 0.196: unknown, not free.
    assert np.array_equal(m.occupancy == -1, img == 205)
    assert np.array_equal(m.occupancy == 0, img == 254)
    assert np.array_equal(m.occupancy == 100, img == 0)
    assert (m.grid.width, m.grid.height, m.grid.origin_x, m.grid.origin_y) == (384, 384, -10, -10)


def test_depot_higher_free_thresh_makes_205_free(shared_data):
    m = read_map_server(shared_data / "nav2_maps" / "depot.yaml")
    assert np.count_nonzero(m.occupancy == -1) == 0  # 0.196 < free_thresh 0.25
    assert m.occupancy.shape == (307, 604)


def test_ten_by_ten_inflates_to_nav2_counts(shared_data):
    # nav2 testInflation: static map, inflation radius 1 m, inscribed radius 1 m, csf 1.
    m = read_map_server(shared_data / "nav2_maps" / "TenByTen.yaml")
    costs = m.to_costs()  # track_unknown_space false: the 179-grey cell is free
    assert np.count_nonzero(costs == 254) == 20
    out = inflate(costs, m.grid.resolution, InflationParams(1.0, 1.0, 1.0))
    assert np.count_nonzero(out == 254) == 20
    assert np.count_nonzero(out == 253) == 28


# --------------------------------------------------------------------------------------------
# map_server round trips
# --------------------------------------------------------------------------------------------


def test_trinary_round_trip_follows_map_saver_thresholds(tmp_path):
    files = write_map_server(tmp_path / "layer", ALL_COSTS, GRID16, yaw=0.25)
    assert files.yaml.name == "layer.yaml" and files.image.name == "layer.pgm"
    m = read_map_server(files.yaml)
    occ = to_occupancy_grid(ALL_COSTS).astype(int)
    # map_saver with free_thresh 0.196: <= 20 free (254), >= 65 occupied (0), else 205, which
    # loads back as unknown (1 - 205/255 = 0.19608 > 0.196).
    want = np.where(occ < 0, -1, np.where(occ <= 20, 0, np.where(occ >= 65, 100, -1)))
    assert np.array_equal(m.occupancy, want)
    assert m.grid == GRID16 and m.yaw == 0.25
    data = files.image.read_bytes()
    assert data.startswith(b"P5\n16 16\n255\n")
    pixels = np.frombuffer(data[len(b"P5\n16 16\n255\n") :], np.uint8).reshape(16, 16)
    assert set(np.unique(pixels).tolist()) == {0, 205, 254}
    # Image row 0 is the top of the map: our last row (highest y) with costs 240..255.
    assert pixels[0].tolist() == [0] * 15 + [205]
    assert pixels[15, 0] == 254  # cost 0 at cell (0, 0), bottom-left


def test_raw_round_trip_keeps_every_cost(tmp_path):
    files = write_map_server(tmp_path / "raw", ALL_COSTS, GRID16, mode="raw")
    assert "mode: raw\n" in files.yaml.read_text()
    m = read_map_server(files.yaml)
    assert np.array_equal(m.raw, ALL_COSTS)
    # What map_server itself publishes: values 0..100 as they are, everything above unknown.
    want = np.where(ALL_COSTS <= 100, ALL_COSTS.astype(int), -1)
    assert np.array_equal(m.occupancy, want)


def test_occupancy_writer_matches_map_saver(tmp_path):
    occ = np.array([[-1, 0, 25, 26], [64, 65, 100, 50]], np.int8)
    g = GridSpec(0.5, 4, 2)
    # nav2 map_saver's own thresholds (free 0.25): 25 is still free.
    tri = write_occupancy_map(tmp_path / "o", occ, g, free_thresh=0.25)
    px = cv2.imread(str(tri.image), cv2.IMREAD_UNCHANGED)
    assert px.tolist() == [[205, 0, 0, 205], [205, 254, 254, 205]]  # top row = occ row 1
    # ... and with them map_server reads the unknown grey back as free: the known trap.
    assert (read_map_server(tri.yaml).occupancy[0] == [0, 0, 0, 0]).all()
    ours = write_occupancy_map(tmp_path / "d", occ, g)  # default free_thresh 0.196
    assert np.array_equal(
        read_map_server(ours.yaml).occupancy, [[-1, 0, -1, -1], [-1, 100, 100, -1]]
    )
    raw = write_occupancy_map(tmp_path / "r", occ, g, mode="raw")
    assert cv2.imread(str(raw.image), cv2.IMREAD_UNCHANGED)[1].tolist() == [255, 0, 25, 26]
    assert np.array_equal(read_map_server(raw.yaml).occupancy, occ)
    with pytest.raises(ConfigError, match="map mode: expected 'trinary' or 'raw' for writing"):
        write_occupancy_map(tmp_path / "s", occ, g, mode="scale")
    with pytest.raises(ConfigError, match="map thresholds"):
        write_map_server(tmp_path / "t", ALL_COSTS, GRID16, free_thresh=0.7)


def test_negate_inverts_trinary(shared_data, tmp_path):
    maps = shared_data / "nav2_maps"
    plain = read_map_server(maps / "testmap.yaml").occupancy
    neg = read_map_server(write_yaml(tmp_path / "n.yaml", maps / "testmap.png", negate=1))
    assert np.array_equal(neg.occupancy, np.where(plain == 100, 0, 100))


def test_scale_mode_and_alpha_rules(tmp_path):
    # BGRA pixels: opaque black, opaque white, transparent white, opaque grey 128.
    img = np.array(
        [[[0, 0, 0, 255], [255, 255, 255, 255], [255, 255, 255, 0], [128] * 4]], np.uint8
    )
    img[0, 3, 3] = 255
    cv2.imwrite(str(tmp_path / "a.png"), img)
    scale = read_map_server(write_yaml(tmp_path / "s.yaml", "a.png", mode="scale"))
    # grey 128: occ 0.49804 -> rint((0.49804 - 0.196) / (0.65 - 0.196) * 100) = 67.
    assert scale.occupancy[0].tolist() == [100, 0, -1, 67]
    tri = read_map_server(write_yaml(tmp_path / "t.yaml", "a.png", mode="trinary"))
    # Trinary averages alpha in: opaque black (0 + 0 + 0 + 1) / 4 -> occ 0.75: occupied;
    # transparent white (1 + 1 + 1 + 0) / 4 -> occ 0.25 and opaque grey 128 -> occ 0.374: unknown.
    assert tri.occupancy[0].tolist() == [100, 0, -1, -1]
    raw = read_map_server(write_yaml(tmp_path / "r.yaml", "a.png", mode="raw"))
    assert raw.occupancy[0].tolist() == [0, -1, -1, -1] and raw.raw[0].tolist() == [
        0,
        255,
        255,
        128,
    ]


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"image": None}, "field 'image': expected an image file name"),
        ({"resolution": None}, "field 'resolution': missing"),
        ({"resolution": "fine"}, "field 'resolution': expected a number"),
        ({"origin": [1, 2]}, r"field 'origin': expected \[x, y, yaw\]"),
        ({"mode": "fancy"}, "field 'mode': expected one of trinary, scale, raw"),
        ({"negate": 0.5}, "field 'negate': expected 0/1 or true/false"),
        ({"free_thresh": None}, "field 'free_thresh': missing"),
        ({"image": "missing.pgm"}, r"field 'image' \(.*missing.pgm\): image file not found"),
    ],
)
def test_map_yaml_errors_name_file_and_field(tmp_path, fields, message):
    (tmp_path / "ok.pgm").write_bytes(b"P5\n1 1\n255\n\x00")
    y = write_yaml(tmp_path / "bad.yaml", "ok.pgm", **fields)
    with pytest.raises(ConfigError, match=r"bad\.yaml: " + message):
        read_map_server(y)


def test_unreadable_yaml_and_image(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml: map YAML not found"):
        read_map_server(tmp_path / "nope.yaml")
    (tmp_path / "broken.yaml").write_text("image: [unclosed\n")
    with pytest.raises(ConfigError, match="broken.yaml: not valid YAML"):
        read_map_server(tmp_path / "broken.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="list.yaml: expected a YAML mapping"):
        read_map_server(tmp_path / "list.yaml")
    (tmp_path / "junk.pgm").write_bytes(b"not an image")
    with pytest.raises(ConfigError, match=r"junk.pgm\): not a readable image"):
        read_map_server(write_yaml(tmp_path / "j.yaml", "junk.pgm"))


# --------------------------------------------------------------------------------------------
# RViz colours
# --------------------------------------------------------------------------------------------


def test_rviz_palette_entries():
    p = rviz_costmap_palette()
    assert p[0].tolist() == [0, 0, 0, 0]
    assert p[1].tolist() == [2, 0, 253, 255] and p[98].tolist() == [249, 0, 6, 255]
    assert p[99].tolist() == [0, 255, 255, 255] and p[100].tolist() == [255, 0, 255, 255]
    assert p[101].tolist() == [0, 255, 0, 255] and p[128].tolist() == [255, 0, 0, 255]
    assert p[254].tolist() == [255, 255, 0, 255] and p[255].tolist() == [0x70, 0x89, 0x86, 255]


def test_costmap_palette_is_rviz_after_translation():
    c = costmap_palette()
    assert c[0, 3] == 0
    assert c[128].tolist() == [127, 0, 128, 255]  # cost 128 -> occupancy 50 -> v = 127
    assert c[253].tolist() == [0, 255, 255, 255] and c[254].tolist() == [255, 0, 255, 255]
    assert c[255].tolist() == [0x70, 0x89, 0x86, 255]
    assert costmap_palette("white")[0].tolist() == [255, 255, 255, 255]
    with pytest.raises(ConfigError, match="costmap background"):
        costmap_palette("black")


def test_png_is_rgba_north_up(tmp_path):
    costs = np.zeros((3, 2), np.uint8)
    costs[0, 0] = 254  # bottom-left cell
    costs[2, 1] = 253  # top-right cell
    costs[1, 0] = 255
    path = write_costmap_png(tmp_path / "c.png", costs)
    bgra = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert bgra.shape == (3, 2, 4)
    rgba = bgra[..., [2, 1, 0, 3]]
    assert rgba[2, 0].tolist() == [255, 0, 255, 255]  # lethal magenta, bottom row of the image
    assert rgba[0, 1].tolist() == [0, 255, 255, 255]  # inscribed cyan, top row
    assert rgba[1, 0].tolist() == [0x70, 0x89, 0x86, 255]
    assert rgba[0, 0, 3] == 0  # free: transparent
    assert np.array_equal(colorize_costmap(costs), rgba)
    white = cv2.imread(
        str(write_costmap_png(tmp_path / "w.png", costs, background="white")), cv2.IMREAD_UNCHANGED
    )
    assert white[0, 0].tolist() == [255, 255, 255, 255]


# --------------------------------------------------------------------------------------------
# NPY, JSON, snapshots, atomic writes
# --------------------------------------------------------------------------------------------


def test_npy_and_json(tmp_path):
    npy = write_costmap_npy(tmp_path / "c.npy", ALL_COSTS)
    back = np.load(npy)
    assert back.dtype == np.uint8 and np.array_equal(back, ALL_COSTS)
    p = InflationParams(0.55, 10.0, 0.1)
    js = write_costmap_json(
        tmp_path / "c.json",
        "fused",
        ALL_COSTS,
        GRID16,
        1_700_000_000_123,
        {"inflation": p, "max_range": float("inf")},
    )
    doc = json.loads(js.read_text())
    assert doc["layer"] == "fused" and doc["stamp_ns"] == 1_700_000_000_123
    assert doc["origin"] == [-3.25, 1.5, 0.0] and (doc["width"], doc["height"]) == (16, 16)
    assert doc["counts"] == {"free": 1, "inflated": 252, "inscribed": 1, "lethal": 1, "unknown": 1}
    assert doc["params"]["inflation"]["cost_scaling_factor"] == 10.0
    assert doc["params"]["max_range"] == "inf"


def test_export_snapshot_writes_every_format(tmp_path):
    costs = np.zeros((20, 30), np.uint8)
    costs[10, 5] = 254
    grid = GridSpec(0.05, 30, 20, 1.0, 2.0)
    costs = inflate(costs, 0.05)
    files = export_snapshot(tmp_path / "out", "stereo", costs, grid, InflationParams(), 42)
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == sorted(
        [
            "stereo_42.yaml",
            "stereo_42.pgm",
            "stereo_42_raw.yaml",
            "stereo_42_raw.pgm",
            "stereo_42.png",
            "stereo_42.npy",
            "stereo_42.json",
        ]
    )
    assert np.array_equal(read_map_server(files.raw_yaml).raw, costs)
    assert read_map_server(files.yaml).grid == GridSpec(0.05, 30, 20, 1.0, 2.0, "map")
    doc = json.loads(files.json.read_text())
    assert doc["files"]["raw_pgm"] == "stereo_42_raw.pgm" and doc["frame_id"] == "odom"
    with pytest.raises(ConfigError, match="layer name: expected letters"):
        export_snapshot(tmp_path, "../evil", costs, grid, {}, 1)


def test_writes_are_atomic(tmp_path, monkeypatch):
    target = tmp_path / "c.npy"
    write_costmap_npy(target, ALL_COSTS)
    write_costmap_npy(target, np.zeros((2, 2), np.uint8))  # replaces
    assert np.load(target).shape == (2, 2)

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(export.os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write_costmap_npy(target, ALL_COSTS)
    assert np.load(target).shape == (2, 2)  # the old file is untouched
    assert sorted(os.listdir(tmp_path)) == ["c.npy"]  # and no temporary file is left


# --------------------------------------------------------------------------------------------
# Clouds
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("writer", [write_cloud_ply, write_cloud_pcd])
def test_clouds_round_trip_through_open3d(tmp_path, writer):
    import open3d as o3d

    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 5, (50, 3))
    rgb = rng.integers(0, 256, (50, 3), dtype=np.uint8)
    ext = ".ply" if writer is write_cloud_ply else ".pcd"
    path = writer(tmp_path / f"cloud{ext}", pts, rgb)
    back = o3d.io.read_point_cloud(str(path))
    assert np.allclose(np.asarray(back.points), pts, atol=1e-5)
    assert np.allclose(np.asarray(back.colors) * 255, rgb, atol=0.6)
    assert sorted(os.listdir(tmp_path)) == [f"cloud{ext}"]
    with pytest.raises(ConfigError, match=f"expected a '{ext}' file name"):
        writer(tmp_path / "cloud.xyz", pts)
    with pytest.raises(ValueError, match=r"points: expected \(N, 3\)"):
        writer(tmp_path / f"c{ext}", pts[:, :2])
