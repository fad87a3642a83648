"""Native-scale crops: polygon clipping against closed forms, and a cropped data set that keeps
pixel scale, labels and the data.yaml an ultralytics loader needs."""

from __future__ import annotations

import yaml
from PIL import Image

from tapvision_train.crops import clip_polygon, make_crops, polygon_area


def test_clip_polygon_closed_forms():
    square = [(0, 0), (10, 0), (10, 10), (0, 10)]
    assert polygon_area(clip_polygon(square, 5, 5, 20, 20)) == 25.0  # a corner quarter
    assert polygon_area(clip_polygon(square, -1, -1, 11, 11)) == 100.0  # untouched
    assert clip_polygon(square, 20, 20, 30, 30) == []  # disjoint
    tri = [(0, 0), (10, 0), (0, 10)]  # area 50; the strip x in [0, 5] keeps 50 - 12.5
    assert abs(polygon_area(clip_polygon(tri, 0, -1, 5, 11)) - 37.5) < 1e-12
    # A concave "U": clipping off its bottom leaves the two arms (one polygon, zero-width joins).
    u = [(0, 0), (3, 0), (3, 7), (7, 7), (7, 0), (10, 0), (10, 10), (0, 10)]
    assert abs(polygon_area(clip_polygon(u, -1, -1, 11, 5)) - 30.0) < 1e-12


def test_make_crops_keeps_scale_and_labels(tmp_path):
    src = tmp_path / "src"
    (src / "images" / "train").mkdir(parents=True)
    (src / "labels" / "train").mkdir(parents=True)
    w, h = 64, 40
    Image.new("RGB", (w, h), (10, 20, 30)).save(src / "images" / "train" / "a.png")
    # A trunk x in [30, 40] over the full height, a 4x4 start area at (36..40, 10..14).
    trunk = [(30, 0), (40, 0), (40, 40), (30, 40)]
    start = [(36, 10), (40, 10), (40, 14), (36, 14)]
    line = lambda c, p: f"{c} " + " ".join(f"{x / w} {y / h}" for x, y in p)  # noqa: E731
    (src / "labels" / "train" / "a.txt").write_text(line(1, trunk) + "\n" + line(2, start) + "\n")
    (src / "data.yaml").write_text("train: images/train\nnc: 4\nnames: [t, trunk, s, e]\n")
    counts = make_crops(src / "data.yaml", tmp_path / "out", size=32, per_image=3, seed=1)
    assert counts == {"train": 3}
    cfg = yaml.safe_load((tmp_path / "out" / "data.yaml").read_text())
    assert cfg["train"] == "images/train" and cfg["nc"] == 4 and "path" not in cfg
    for k in range(3):
        im = Image.open(tmp_path / "out" / "images" / "train" / f"a_{k}.png")
        assert im.size == (32, 32)  # a crop, not a resize: objects keep their pixel size
        rows = [r.split() for r in (tmp_path / "out" / "labels" / "train" / f"a_{k}.txt").read_text().splitlines()]
        classes = [int(r[0]) for r in rows]
        assert 1 in classes, "the crop holds the trunk"
        for r in rows:
            xy = [float(v) * 32 for v in r[1:]]
            pts = list(zip(xy[0::2], xy[1::2]))
            area = polygon_area(pts)
            if int(r[0]) == 1:
                assert abs(area - 10 * 32) < 1e-3  # full crop height, 10 px wide
            else:
                assert abs(area - 16) < 1e-3  # the start area is whole and unscaled
