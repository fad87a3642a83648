"""`tapvision_train labelme`: Labelme JSON (written to Labelme's documented schema) to a data set,
what it skips and why, and the round trip Labelme -> data set -> `tapvision eval --data`."""

from __future__ import annotations

import base64
import io
import json
import subprocess

import pytest
from conftest import MODELS, tapvision_bin
from PIL import Image

from tapvision_train.cli import main
from tapvision_train.labelme import LabelmeError, convert


def shape(label, points, kind="polygon", group_id=None):
    """One entry of Labelme's `shapes` list, with every key Labelme 5 writes."""
    return {"label": label, "points": points, "group_id": group_id, "description": "", "shape_type": kind,
            "flags": {}, "mask": None}


def labelme_doc(image_path, shapes, w, h, image_data=None):
    return {"version": "5.5.0", "flags": {}, "shapes": shapes, "imagePath": image_path, "imageData": image_data,
            "imageHeight": h, "imageWidth": w}


def png_bytes(w, h):
    buf = io.BytesIO()
    Image.new("RGB", (w, h), (90, 70, 50)).save(buf, format="PNG")
    return buf.getvalue()


@pytest.fixture
def labelme_dir(tmp_path):
    src = tmp_path / "labelme"
    src.mkdir()
    (src / "a.png").write_bytes(png_bytes(100, 50))
    (src / "a.json").write_text(json.dumps(labelme_doc("a.png", [
        shape("trunk", [[10, 0], [40, 0], [40, 50], [10, 50]]),
        shape("Tapped Area", [[12, 10], [38, 14], [38, 20], [12, 16]]),  # case and spaces
        shape("start-area", [[30, 8], [36, 12]], kind="rectangle"),      # a rectangle: 2 corners
        shape("end_area", [[-5, 5], [8, 5], [8, 12]]),                  # one point outside: clipped
        shape("trunk", [[50, 25], [55, 25]], kind="circle"),             # not a polygon
        shape("branch", [[1, 1], [2, 1], [2, 2]]),                        # unknown class
        shape("trunk", [[1, 1], [2, 2]]),                                  # too few points
    ], 100, 50)))
    (src / "b.json").write_text(json.dumps(labelme_doc(
        "missing-on-purpose.png", [shape("trunk", [[0, 0], [10, 0], [10, 10]])], 20, 10,
        image_data=base64.b64encode(png_bytes(20, 10)).decode())))  # embedded image
    (src / "c.json").write_text(json.dumps(labelme_doc("nowhere.png", [], 20, 10)))  # no image at all
    (src / "d.json").write_text("{ not json")
    return src


def test_converts_polygons_and_reports_what_it_skips(labelme_dir, tmp_path):
    out = tmp_path / "set"
    r = convert(labelme_dir, out, val=0.0)
    assert r.images == {"train": 2, "val": 0}
    assert r.instances == {"tapped_area": 1, "trunk": 2, "start_area": 1, "end_area": 1}
    assert r.clipped_points == 1
    reasons = {(s["file"], s.get("shape")): s["reason"] for s in r.skipped}
    assert "shape_type 'circle'" in reasons[("a.json", 4)]
    assert "'branch' is not one of" in reasons[("a.json", 5)]
    assert "needs 3 points" in reasons[("a.json", 6)]
    assert "not found and no imageData" in reasons[("c.json", None)]
    assert "not a Labelme JSON file" in reasons[("d.json", None)]
    lines = (out / "labels" / "train" / "a.txt").read_text().splitlines()
    assert lines[0] == "1 0.100000 0.000000 0.400000 0.000000 0.400000 1.000000 0.100000 1.000000"
    assert lines[2].split()[0] == "2" and len(lines[2].split()) == 9  # the rectangle's four corners
    assert lines[3] == "3 0.000000 0.100000 0.080000 0.100000 0.080000 0.240000"  # x = -5 clipped to 0
    assert (out / "images" / "train" / "b.png").read_bytes() == base64.b64decode(
        json.loads((labelme_dir / "b.json").read_text())["imageData"])
    coco = json.loads((out / "annotations" / "instances_train.json").read_text())
    assert [c["name"] for c in coco["categories"]] == ["tapped_area", "trunk", "start_area", "end_area"]
    assert len(coco["annotations"]) == 5 and {a["category_id"] for a in coco["annotations"]} == {1, 2, 3, 4}
    trunk = next(a for a in coco["annotations"] if a["category_id"] == 2 and a["image_id"] == 1)
    assert trunk["area"] == 30 * 50 and trunk["bbox"] == [10, 0, 30, 50]
    assert json.loads((out / "report.json").read_text())["skipped"] == r.skipped
    assert "names:\n  0: tapped_area" in (out / "data.yaml").read_text()


def test_split_refusals_and_overwrite(labelme_dir, tmp_path):
    out = tmp_path / "set"
    r = convert(labelme_dir, out, val=0.5, seed=3)
    assert r.images["train"] + r.images["val"] == 2 and r.images["val"] >= 1
    with pytest.raises(LabelmeError, match="not empty"):
        convert(labelme_dir, out)
    again = convert(labelme_dir, out, val=0.0, overwrite=True)  # the old split's files are gone
    assert again.images == {"train": 2, "val": 0} and not any((out / "labels" / "val").iterdir())
    with pytest.raises(LabelmeError, match="inside the Labelme folder"):
        convert(labelme_dir, labelme_dir / "set")
    with pytest.raises(LabelmeError, match=r"\[0, 1\)"):
        convert(labelme_dir, tmp_path / "other", val=1.0)
    assert main(["labelme", "--in", str(tmp_path / "nope"), "--out", str(tmp_path / "x")]) == 1


def test_labelme_to_dataset_to_eval_round_trip(tmp_path):
    """Frames of `tapvision synth`, their label polygons written as Labelme files (pixel
    coordinates), converted, and evaluated by `tapvision eval --data` with the bundled model: the
    converted labels must be the synth's own (same polygons) and the metrics those of the model."""
    exe = tapvision_bin()
    if exe is None or not exe.exists():
        pytest.fail("the engine binary is needed (cargo build --release, or set TAPVISION_BIN)")
    synth = tmp_path / "synth"
    subprocess.run([str(exe), "synth", "--out", str(synth), "--count", "2", "--seed", "20261214", "--size", "640x360",
                    "--styles", "classic"],
                   check=True, capture_output=True)
    src = tmp_path / "labelme"
    src.mkdir()
    names = ["tapped_area", "trunk", "start_area", "end_area"]
    for frame in sorted((synth / "frames").iterdir()):
        (src / f"{frame.name}.png").write_bytes((frame / "color.png").read_bytes())
        shapes = []
        for line in (frame / "labels.txt").read_text().splitlines():
            c, *v = line.split()
            pts = [[float(v[k]) * 640, float(v[k + 1]) * 360] for k in range(0, len(v), 2)]
            shapes.append(shape(names[int(c)], pts))
        (src / f"{frame.name}.json").write_text(json.dumps(labelme_doc(f"{frame.name}.png", shapes, 640, 360)))
    out = tmp_path / "set"
    assert main(["labelme", "--in", str(src), "--out", str(out), "--val", "0.5"]) == 0
    for txt in (out / "labels").glob("*/*.txt"):
        ours = txt.read_text().split()
        theirs = (synth / "frames" / txt.stem / "labels.txt").read_text().split()
        assert len(ours) == len(theirs)
        assert all(abs(float(a) - float(b)) <= 2e-6 for a, b in zip(ours, theirs))
    ev = tmp_path / "eval"
    r = subprocess.run([str(exe), "eval", "--data", str(out), "--split", "all", "--weights",
                        str(MODELS / "yolov8n-rubber.safetensors"), "--out", str(ev)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    (group,) = json.loads((ev / "metrics.json").read_text())["detection"]["groups"]
    assert group["images"] == 2
    masks = {c["class_id"]: c for c in group["mask"]["classes"]}
    assert [masks[k]["n_gt"] for k in range(4)] == [2, 2, 2, 2]  # every converted instance is ground truth
    # the bundled model segments the tapped area and the trunk of its own renderer's frames
    assert masks[0]["ap50"] >= 0.9 and masks[1]["ap50"] >= 0.9, {k: c["ap50"] for k, c in masks.items()}
