"""Native-scale crops of a YOLO-seg data set, for training small objects cheaply on a CPU.

Why: the start and end areas are about 5x14 px in a 640x360 frame. Training at ``imgsz 320`` on the
whole frame halves them (2.5x7 px, below what even the P2 level resolves), while training at 640
costs four times as much per image. A 320x320 crop of the 640x360 frame, trained at ``imgsz 320``,
keeps every object at the scale it has when the engine runs the whole frame at ``imgsz 640``: a
convolutional network does not care how big the canvas is, only how big the objects are.

Each crop is placed so that it holds the target trunk (class ``keep_class``, the widest instance)
horizontally, with a random offset; polygons are clipped to the crop (Sutherland-Hodgman against
the crop rectangle, exact for any simple polygon) and dropped when less than ``min_area_px``
remains. The output is an ordinary ultralytics data set with its own ``data.yaml``.
"""

from __future__ import annotations

import random
from pathlib import Path

import yaml
from PIL import Image

IMG_EXT = (".png", ".jpg", ".jpeg", ".bmp")


def clip_polygon(poly: list[tuple[float, float]], x0: float, y0: float, x1: float, y1: float):
    """Clip a polygon (pixel coordinates) to the rectangle [x0,x1]x[y0,y1]."""

    def clip(pts, inside, cross):
        out = []
        for i, cur in enumerate(pts):
            prev = pts[i - 1]
            if inside(cur):
                if not inside(prev):
                    out.append(cross(prev, cur))
                out.append(cur)
            elif inside(prev):
                out.append(cross(prev, cur))
        return out

    def at_x(x):
        return lambda p, q: (x, p[1] + (q[1] - p[1]) * (x - p[0]) / (q[0] - p[0]))

    def at_y(y):
        return lambda p, q: (p[0] + (q[0] - p[0]) * (y - p[1]) / (q[1] - p[1]), y)

    pts = list(poly)
    for inside, cross in (
        (lambda p: p[0] >= x0, at_x(x0)),
        (lambda p: p[0] <= x1, at_x(x1)),
        (lambda p: p[1] >= y0, at_y(y0)),
        (lambda p: p[1] <= y1, at_y(y1)),
    ):
        if not pts:
            break
        pts = clip(pts, inside, cross)
    return pts


def polygon_area(pts) -> float:
    return 0.5 * abs(sum(p[0] * q[1] - q[0] * p[1] for p, q in zip(pts, pts[1:] + pts[:1])))


def _read_labels(path: Path, w: int, h: int):
    out = []
    if not path.exists():
        return out
    for line in path.read_text().splitlines():
        v = line.split()
        if len(v) < 7:
            continue
        xy = [float(t) for t in v[1:]]
        out.append((int(v[0]), [(xy[i] * w, xy[i + 1] * h) for i in range(0, len(xy) - 1, 2)]))
    return out


def crop_split(src_img: Path, src_lbl: Path, dst_img: Path, dst_lbl: Path, size: int, per_image: int,
               keep_class: int, min_area_px: float, rng: random.Random) -> int:
    dst_img.mkdir(parents=True, exist_ok=True)
    dst_lbl.mkdir(parents=True, exist_ok=True)
    n = 0
    for img_path in sorted(p for p in src_img.iterdir() if p.suffix.lower() in IMG_EXT):
        im = Image.open(img_path)
        w, h = im.size
        cw, ch = min(size, w), min(size, h)
        labels = _read_labels(src_lbl / (img_path.stem + ".txt"), w, h)
        targets = [p for c, p in labels if c == keep_class]
        if targets:
            t = max(targets, key=lambda p: max(x for x, _ in p) - min(x for x, _ in p))
            lo, hi = min(x for x, _ in t), max(x for x, _ in t)
        else:
            lo, hi = 0.0, float(w)
        for k in range(per_image):
            # Any left edge that keeps the trunk's centre at least a quarter-crop from either side.
            cx = 0.5 * (lo + hi)
            xmin = max(0.0, cx - 0.75 * cw)
            xmax = min(float(w - cw), cx - 0.25 * cw)
            x0 = int(round(rng.uniform(xmin, max(xmin, xmax))))
            y0 = rng.randint(0, h - ch)
            lines = []
            for c, poly in labels:
                clipped = clip_polygon(poly, x0, y0, x0 + cw, y0 + ch)
                if len(clipped) < 3 or polygon_area(clipped) < min_area_px:
                    continue
                xy = " ".join(f"{(x - x0) / cw:.6f} {(y - y0) / ch:.6f}" for x, y in clipped)
                lines.append(f"{c} {xy}")
            stem = f"{img_path.stem}_{k}"
            im.crop((x0, y0, x0 + cw, y0 + ch)).save(dst_img / f"{stem}.png")
            (dst_lbl / f"{stem}.txt").write_text("\n".join(lines) + ("\n" if lines else ""))
            n += 1
    return n


def make_crops(data: str | Path, out: str | Path, size: int = 320, per_image: int = 1, keep_class: int = 1,
               min_area_px: float = 4.0, seed: int = 0) -> dict[str, int]:
    """Write native-scale crops of every split of ``data`` (a data.yaml) to ``out``; returns counts."""
    data = Path(data)
    cfg = yaml.safe_load(data.read_text())
    root = Path(cfg["path"]) if cfg.get("path") else data.parent
    if not root.is_absolute() and cfg.get("path"):
        root = data.parent / root
    out = Path(out)
    rng = random.Random(seed)
    counts = {}
    new = {k: v for k, v in cfg.items() if k not in ("path", "train", "val", "test")}
    for split in ("train", "val", "test"):
        rel = cfg.get(split)
        if not rel:
            continue
        src_img = root / rel
        if not src_img.is_dir():
            raise FileNotFoundError(f"{split} images folder {src_img} does not exist")
        src_lbl = Path(str(src_img).replace("/images/", "/labels/").replace("\\images\\", "\\labels\\"))
        if src_lbl == src_img:
            src_lbl = src_img.parent.parent / "labels" / src_img.name
        counts[split] = crop_split(src_img, src_lbl, out / "images" / split, out / "labels" / split, size,
                                   per_image, keep_class, min_area_px, rng)
        new[split] = f"images/{split}"
    head = f"# Native-scale {size}x{size} crops of {data.name} (python -m tapvision_train crops).\n"
    (out / "data.yaml").write_text(head + yaml.safe_dump(new, sort_keys=False))
    return counts
