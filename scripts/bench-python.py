"""Per-frame overhead of the Python bindings over the library call they wrap.

    .venv/bin/pip install ./bindings/python
    target/release/tapvision synth --out /tmp/frames --count 3 --seed 20261214 --size 640x360 --styles classic
    .venv/bin/python scripts/bench-python.py /tmp/frames/frames/* --runs 5

For every frame, `Pipeline.solve` is timed around the Python call (array checks, the pixel copy,
detection, the pose pipeline, numpy outputs) and compared with `timing_ms["library_call"]`, the same
call's detection + pose pipeline measured inside Rust. Prints the medians and the overhead in %.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from PIL import Image

import tapvision

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description="Python call overhead over the library call")
    ap.add_argument("frames", nargs="+", type=Path)
    ap.add_argument("--weights", default=str(REPO / "models" / "yolov8n-rubber.safetensors"))
    ap.add_argument("--runs", type=int, default=5, help="timed calls per frame, after one untimed")
    args = ap.parse_args()
    pipeline = tapvision.Pipeline(args.weights, str(args.frames[0] / "camera.json"))
    wall, inside = [], []
    for frame in args.frames:
        color = np.asarray(Image.open(frame / "color.png").convert("RGB"))
        depth = np.asarray(Image.open(frame / "depth.png"))
        pipeline.solve(color, depth)  # first call of a size prepares its plans
        for _ in range(args.runs):
            t0 = time.perf_counter()
            sol = pipeline.solve(color, depth)
            wall.append((time.perf_counter() - t0) * 1e3)
            inside.append(sol.timing_ms["library_call"])
    over = [w - i for w, i in zip(wall, inside)]
    print(f"{len(wall)} calls on {len(args.frames)} frames: Python call median {statistics.median(wall):.1f} ms, "
          f"library call {statistics.median(inside):.1f} ms, overhead median {statistics.median(over):.2f} ms "
          f"({100 * statistics.median(o / i for o, i in zip(over, inside)):.2f} %, max "
          f"{100 * max(o / i for o, i in zip(over, inside)):.2f} %)")


if __name__ == "__main__":
    main()
