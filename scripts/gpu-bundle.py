#!/usr/bin/env python3
"""Build the self-contained folder that scripts/gpu-check.sh runs on a GPU machine (issue #17).

  ${PYTHON:-.venv/bin/python} scripts/gpu-bundle.py OUT_DIR [--tapvision target/release/tapvision]

Run it where the repository, its .venv (torch, ultralytics, pnnx, ncnn, the companion in python/)
and a package registry are; the GPU machine then needs only the bundle, a Python with PyTorch
(CUDA) and numpy, and a Vulkan driver. What goes in (docs/benchmarks.md, "GPU check"):

  bin/tapvision                 the release binary (debug info stripped when objcopy is there)
  models/                       the bundled model, models/yolov8n-rubber.safetensors (+ its YAML)
  torch/yolov8n-rubber.torchscript
                                the same weights, Conv+BN fused as ultralytics predict runs them,
                                traced (torch.jit.trace) in export mode: outputs (pred, protos);
                                the device needs no ultralytics
  torch/yolov8n-rubber.pt2      the same module as a torch.export program, dynamic H and W: the
                                fallback where the device's torch has no torch.jit (>= 2.16)
  ncnn/HxW/model.ncnn.{param,bin}
                                the same weights through ultralytics' ncnn export (pnnx), one graph
                                per input size, EMA swapped for bench-peers.py's BatchFreeEMA
  wheels/ncnn-*.whl             ncnn at the pinned version for several CPython versions
  frames/NNNNNN/                held-out synthetic RGB-D frames (color.png, depth.png, camera.json)
  lib/libvulkan.so.1            this machine's Vulkan loader, used only where the device has none
  gpu-check.sh, vulkan-env.sh, gpu-check.py, bench-peers.py   the runner and what it uses
  manifest.json                 versions, file hashes and the agreement check below

Before writing the manifest the builder checks, on one letterboxed frame per size, that the
TorchScript, the torch.export program, ncnn (CPU, fp32) and `tapvision forward` give the same
outputs as the eager PyTorch model built from the safetensors (the companion's
tapvision_train.weights.model_from_weights); it stops with exit status 1 when one disagrees.

The export, same_function, agreement, ncnn_exportable and NcnnRunner helpers are
scripts/bench-peers.py's, imported from it.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import datetime as _dt
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
NCNN_VERSION = "1.0.20261020"  # python/constraints.txt
SIZES = ((640, 640), (384, 640))
FRAME_SEED = 20261214  # tapvision demo's held-out seed (the bundled model was trained on seeds 1-3)

# Agreement limits against eager PyTorch f32 (max |Δ|): loose for rounding, tight for a wrong weight.
LIMITS = {"boxes_px": 0.5, "scores": 5e-3, "coefs": 5e-2, "protos_rel": 5e-3}


def log(msg: str) -> None:
    print(f"[gpu-bundle] {msg}", file=sys.stderr, flush=True)


def load_bench_peers():
    spec = importlib.util.spec_from_file_location("bench_peers", HERE / "bench-peers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if p.returncode != 0:
        tail = (p.stderr.strip() or p.stdout.strip()).splitlines()[-3:]
        raise RuntimeError(f"{' '.join(cmd[:3])} … exited {p.returncode}: {' | '.join(tail)}")
    return p


# ----------------------------------------------------------------------------------------------
# the model, three ways


def yolo_from_weights(weights: Path, workdir: Path):
    """An ultralytics YOLO wrapper (what bench-peers' export/ncnn_exportable take) holding exactly the
    safetensors' tensors, via the companion's model_from_weights."""
    import yaml as pyyaml
    from ultralytics import YOLO
    from tapvision_train.weights import model_from_weights

    net, meta = model_from_weights(weights)
    cfg = json.loads(meta["yaml"])
    stem = Path(str(cfg.get("yaml_file") or weights.stem)).stem  # keeps the scale letter (n)
    local_yaml = workdir / f"{stem}.yaml"
    local_yaml.write_text(pyyaml.safe_dump(cfg, sort_keys=False))
    with bp_chdir(workdir):
        yolo = YOLO(str(local_yaml), task="segment")
    yolo.model.load_state_dict(net.state_dict(), strict=True)
    yolo.model.float().eval()
    names = json.loads(meta.get("names", "[]"))
    yolo.model.names = dict(enumerate(names))
    return yolo, net, meta, len(names) or int(cfg.get("nc", 0))


@contextlib.contextmanager
def bp_chdir(path: Path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


class ExportPair:
    """Factory for the traced module: the fused model in export mode, returning (pred, protos)."""

    @staticmethod
    def make(net):
        import torch.nn as nn

        class Pair(nn.Module):
            def __init__(self, m):
                super().__init__()
                self.m = m

            def forward(self, x):
                y = self.m(x)
                pred, protos = y[0] if isinstance(y[0], (list, tuple)) else y[:2]
                return pred, protos

        return Pair(net)


def eager_outputs(net, x):
    """(pred, protos) of the eager, unfused f32 model in export mode: the reference."""
    import torch

    head = net.model[-1]
    head.export = True
    try:
        with torch.no_grad():
            y = net(torch.from_numpy(x))
    finally:
        head.export = False
    pred, protos = y[0] if isinstance(y[0], (list, tuple)) else y[:2]
    return [pred.numpy(), protos.numpy()]


def trace_torchscript(net, size, path: Path) -> dict:
    """Fuse a copy (Conv+BN, as ultralytics predict and bench-peers' TorchRunner do), put the head in
    export mode with dynamic anchors (so they are computed in the graph, on the input's device,
    not baked in as CPU constants), trace it and save it."""
    import torch

    fused = copy.deepcopy(net).fuse(verbose=False).eval()
    head = fused.model[-1]
    head.export = True
    head.dynamic = True
    pair = ExportPair.make(fused).eval()
    x = torch.zeros(1, 3, *size)
    with torch.no_grad():
        traced = torch.jit.trace(pair, x, strict=False, check_trace=False)
    torch.jit.save(traced, str(path))
    # tensor constants stay on the device they were traced on; there must be none but scalars
    consts = traced.code_with_constants[1].const_mapping if hasattr(traced, "code_with_constants") else {}
    big = {k: list(v.shape) for k, v in consts.items() if isinstance(v, torch.Tensor) and v.numel() > 1}
    code = traced.code
    return {"tensor_constants": big, "cpu_device_in_code": "cpu" in code}


def torchscript_outputs(path: Path, x):
    import torch

    m = torch.jit.load(str(path), map_location="cpu").eval()
    with torch.no_grad():
        pred, protos = m(torch.from_numpy(x))
    return [pred.numpy(), protos.numpy()]


def export_program(net, path: Path) -> dict:
    """The same fused export-mode model as a torch.export program (.pt2) with the input's height and
    width dynamic (multiples of 32): the runner's fallback where torch.jit is gone (torch >= 2.16).
    Its graph names the CPU device it was exported on; the runner moves it with
    torch.export.passes.move_to_device_pass."""
    import torch
    from torch.export import Dim

    fused = copy.deepcopy(net).fuse(verbose=False).eval()
    head = fused.model[-1]
    head.export = True
    head.dynamic = True
    pair = ExportPair.make(fused).eval()
    h, w = Dim("h", min=2, max=64), Dim("w", min=2, max=64)
    ep = torch.export.export(pair, (torch.zeros(1, 3, *SIZES[0]),), dynamic_shapes={"x": {2: 32 * h, 3: 32 * w}},
                             strict=False)
    torch.export.save(ep, str(path))
    return {"dynamic": "H and W: multiples of 32, 64..2048"}


def program_outputs(path: Path, x):
    import torch

    m = torch.export.load(str(path)).module()
    with torch.no_grad():
        pred, protos = m(torch.from_numpy(x))
    return [pred.numpy(), protos.numpy()]


def letterbox(color_png: Path, size):
    """The frame letterboxed into HxW as the engine does it (scale to fit, grey 114 borders,
    centred), RGB, 0..1, NCHW float32."""
    import numpy as np
    from PIL import Image

    h, w = size
    im = Image.open(color_png).convert("RGB")
    s = min(h / im.height, w / im.width)
    nh, nw = round(im.height * s), round(im.width * s)
    if (nh, nw) != (im.height, im.width):
        im = im.resize((nw, nh), Image.BILINEAR)
    canvas = np.full((h, w, 3), 114, dtype=np.uint8)
    top, left = (h - nh) // 2, (w - nw) // 2
    canvas[top : top + nh, left : left + nw] = np.asarray(im)
    return np.ascontiguousarray(canvas.transpose(2, 0, 1)[None].astype(np.float32) / 255.0)


def check_agreement(name: str, a: dict) -> str | None:
    if not a or "error" in a:
        return f"{name}: {a.get('error', 'no outputs') if a else 'no outputs'}"
    bad = []
    for k in ("boxes_px", "scores", "coefs"):
        if a[k] > LIMITS[k]:
            bad.append(f"{k} {a[k]:.3g} > {LIMITS[k]}")
    rel = a["protos"] / max(a["protos_scale"], 1e-6)
    if rel > LIMITS["protos_rel"]:
        bad.append(f"protos {a['protos']:.3g} ({rel:.3g} of their scale) > {LIMITS['protos_rel']}")
    return f"{name}: " + ", ".join(bad) if bad else None


# ----------------------------------------------------------------------------------------------
# the rest of the bundle


def copy_binary(src: Path, dst: Path) -> dict:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src, dst)
    stripped = False
    if shutil.which("objcopy"):
        p = subprocess.run(["objcopy", "--strip-debug", str(dst)], capture_output=True, text=True)
        stripped = p.returncode == 0
    os.chmod(dst, 0o755)
    version = run([str(dst), "--version"]).stdout.strip()
    return {"version": version, "debug_info_stripped": stripped, "source_sha256": sha256(src)}


def render_frames(binary: Path, out: Path, count: int, workdir: Path) -> list[str]:
    ds = workdir / "synth"
    run([str(binary), "synth", "--out", str(ds), "--count", str(count), "--seed", str(FRAME_SEED),
         "--size", "640x360", "--styles", "classic", "--threads", "2"])
    names = []
    for fd in sorted((ds / "frames").iterdir()):
        dst = out / fd.name
        dst.mkdir(parents=True, exist_ok=True)
        for f in ("color.png", "depth.png", "camera.json"):  # no labels.txt: the network must run
            shutil.copy2(fd / f, dst / f)
        names.append(fd.name)
    return names


def get_wheels(out: Path, pythons: list[str], wheel_dir: Path | None) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    got = []
    for v in pythons:
        pattern = f"ncnn-{NCNN_VERSION}-cp{v}-cp{v}-*manylinux*x86_64*.whl"
        found = sorted(wheel_dir.glob(pattern)) if wheel_dir else []
        if not found:
            run([sys.executable, "-m", "pip", "download", f"ncnn=={NCNN_VERSION}", "--no-deps",
                 "--only-binary=:all:", "--implementation", "cp", "--python-version", v, "--abi", f"cp{v}",
                 "--platform", "manylinux_2_28_x86_64", "--platform", "manylinux2014_x86_64",
                 "-d", str(out), "-q"])
            found = sorted(out.glob(pattern))
        if not found:
            raise RuntimeError(f"no ncnn {NCNN_VERSION} wheel for cp{v}")
        for f in found:
            if f.parent != out:
                shutil.copy2(f, out / f.name)
            got.append(f.name)
    return sorted(set(got))


def vulkan_loader(out: Path) -> str | None:
    for d in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib"):
        p = Path(d) / "libvulkan.so.1"
        if p.exists():
            out.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p.resolve(), out / "libvulkan.so.1")
            return p.resolve().name
    return None


def git_commit() -> str | None:
    """HEAD of the repository the scripts come from, with " (modified)" when its files differ."""
    with contextlib.suppress(Exception):
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + (" (modified)" if dirty else "")
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("out", type=Path, help="bundle folder (created; must not be inside the repository)")
    ap.add_argument("--tapvision", type=Path, default=REPO / "target/release/tapvision", help="release binary")
    ap.add_argument("--weights", type=Path, default=REPO / "models/yolov8n-rubber.safetensors")
    ap.add_argument("--frames", type=int, default=6, help="synthetic frames for the whole-frame timing")
    ap.add_argument("--pythons", default="310,311,312,313", help="CPython versions to bring ncnn wheels for")
    ap.add_argument("--wheels", type=Path, default=None,
                    help="folder with ncnn wheels already downloaded (else pip download)")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing bundle folder")
    ap.add_argument("--no-pt2", action="store_true",
                    help="leave out the torch.export program (18 MB; only used where torch.jit is missing)")
    args = ap.parse_args(argv)

    out = args.out.resolve()
    if out == REPO or REPO in out.parents:
        ignored = subprocess.run(["git", "-C", str(REPO), "check-ignore", "-q", str(out)]).returncode == 0
        if not ignored:
            print(f"error: {out} is inside the repository and not git-ignored; put the bundle outside "
                  f"it or under target/", file=sys.stderr)
            return 2
    os.environ.setdefault("YOLO_AUTOINSTALL", "false")
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_VERBOSE", "false")
    bp = load_bench_peers()
    try:
        bp.import_companion()
        import numpy as np
        import ncnn
        import pnnx  # noqa: F401  (ultralytics' ncnn export)
        import torch
        import ultralytics
    except (bp.BenchError, ImportError) as e:
        print(f"error: {e}; the builder needs the repository's venv with the peers extra: "
              f"{bp.PEERS_PIP} (or set PYTHON)", file=sys.stderr)
        return 2
    if out.exists() and any(out.iterdir()):
        if not args.overwrite:
            print(f"error: {out} is not empty (use --overwrite)", file=sys.stderr)
            return 2
        shutil.rmtree(out)
    tapvision = args.tapvision.resolve()
    if not (tapvision.is_file() and os.access(tapvision, os.X_OK)):
        print(f"error: --tapvision {tapvision} is not an executable (cargo build --release)", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)


    torch.set_num_threads(2)
    manifest = {
        "schema": "tapvision-gpu-bundle/1",
        "built_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "source_commit": git_commit(),
        "versions": {"torch": torch.__version__, "ultralytics": ultralytics.__version__,
                     "ncnn": ncnn.__version__, "numpy": np.__version__,
                     "python": sys.version.split()[0]},
        "sizes": [list(s) for s in SIZES],
    }
    work = Path(tempfile.mkdtemp(prefix="tapvision-gpu-bundle-"))
    logfile = work / "export.log"
    try:
        log(f"binary → {out / 'bin/tapvision'}")
        manifest["tapvision"] = copy_binary(tapvision, out / "bin/tapvision")
        binary = out / "bin/tapvision"

        (out / "models").mkdir(exist_ok=True)
        weights = out / "models" / args.weights.name
        shutil.copy2(args.weights, weights)
        yaml_src = args.weights.with_suffix(".yaml")
        if yaml_src.exists():
            shutil.copy2(yaml_src, out / "models" / yaml_src.name)
        manifest["weights"] = {"file": f"models/{weights.name}", "sha256": sha256(weights),
                               "how": "the bundled model's own weights; torch and ncnn are built from "
                                      "this file (tapvision_train.weights.model_from_weights)"}

        log("loading the weights into ultralytics (model_from_weights)")
        mdir = work / "model"
        mdir.mkdir()
        with bp.quiet(logfile):
            yolo, net, meta, nc = yolo_from_weights(weights, mdir)
        manifest["weights"]["nc"] = nc

        log(f"frames: {args.frames} synthetic 640x360 frames, seed {FRAME_SEED}")
        manifest["frames"] = {"seed": FRAME_SEED, "size": "640x360",
                              "names": render_frames(binary, out / "frames", args.frames, work)}
        first_color = out / "frames" / manifest["frames"]["names"][0] / "color.png"

        (out / "torch").mkdir(exist_ok=True)
        ts_path = out / "torch" / "yolov8n-rubber.torchscript"
        log("TorchScript (fused, export mode, traced at 640x640)")
        with bp.quiet(logfile):
            ts_info = trace_torchscript(net, SIZES[0], ts_path)
        manifest["torchscript"] = {"file": "torch/yolov8n-rubber.torchscript", "traced_at": list(SIZES[0]),
                                   "fused": True, **ts_info}
        if ts_info["tensor_constants"]:
            log(f"warning: the trace holds tensor constants {ts_info['tensor_constants']}")
        pt2_path = out / "torch" / "yolov8n-rubber.pt2"
        if args.no_pt2:
            pt2_path = None
        else:
            log("torch.export program (fallback for torch without torch.jit)")
            with bp.quiet(logfile):
                pt2_info = export_program(net, pt2_path)
            manifest["torch_export"] = {"file": "torch/yolov8n-rubber.pt2", "fused": True, **pt2_info}

        log("ncnn: BatchFreeEMA swap and ultralytics' ncnn export per size")
        ncnn_model, swapped = bp.ncnn_exportable(yolo)
        manifest["ncnn"] = {"batch_free_ema": {"modules": swapped, **bp.same_function(yolo, ncnn_model, 0)},
                            "sizes": {}}
        agreement, problems = {}, []
        for size in SIZES:
            tag = f"{size[0]}x{size[1]}"
            log(f"ncnn export {tag}")
            d = bp.export(ncnn_model, "ncnn", size, work / "ncnn" / tag, logfile)
            dst = out / "ncnn" / tag
            dst.mkdir(parents=True, exist_ok=True)
            param = next(d.glob("*.param"))
            for f in (param, param.with_suffix(".bin")):
                shutil.copy2(f, dst / f.name)
            manifest["ncnn"]["sizes"][tag] = {"param": f"ncnn/{tag}/{param.name}",
                                              "bin": f"ncnn/{tag}/{param.with_suffix('.bin').name}"}

            log(f"agreement {tag}: eager torch vs TorchScript, ncnn CPU fp32, tapvision forward")
            x = letterbox(first_color, size)
            ref = eager_outputs(net, x)
            outs = {"torchscript": torchscript_outputs(ts_path, x)}
            if pt2_path is not None:
                outs["torch-export"] = program_outputs(pt2_path, x)
            runner = bp.NcnnRunner(dst, False, 2, 0, True)
            try:
                outs["ncnn-cpu-fp32"] = runner(x[0])
            finally:
                runner.close()
            outs["tapvision"] = bp.tapvision_outputs(binary, weights, x, work)
            agreement[tag] = {}
            for k, o in outs.items():
                a = bp.agreement(ref, o, nc)
                agreement[tag][k] = a
                msg = check_agreement(f"{tag} {k}", a)
                log(f"  {k}: " + (", ".join(f"{n} {v:.3g}" for n, v in a.items()) if "error" not in a else a["error"]))
                if msg:
                    problems.append(msg)
        manifest["agreement"] = {"reference": "eager PyTorch f32 (unfused) on the first frame, letterboxed",
                                 "limits": LIMITS, "max_abs_diff": agreement, "ok": not problems}
        if problems:
            for p in problems:
                log(f"DISAGREES: {p}")
            (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
            return 1

        log("ncnn wheels")
        manifest["wheels"] = get_wheels(out / "wheels", [v.strip() for v in args.pythons.split(",") if v.strip()],
                                        args.wheels)
        loader = vulkan_loader(out / "lib")
        manifest["vulkan_loader"] = f"lib/libvulkan.so.1 (from {loader})" if loader else None

        for f in ("gpu-check.sh", "vulkan-env.sh", "gpu-check.py", "bench-peers.py"):
            shutil.copy2(HERE / f, out / f)
        os.chmod(out / "gpu-check.sh", 0o755)
        files = sorted(p for p in out.rglob("*") if p.is_file() and p.name != "manifest.json")
        manifest["files"] = {str(p.relative_to(out)): {"bytes": p.stat().st_size, "sha256": sha256(p)} for p in files}
        manifest["bytes"] = sum(v["bytes"] for v in manifest["files"].values())
        manifest["run"] = "bash gpu-check.sh --out gpu-check.json"
        (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
        log(f"bundle ready: {out} ({manifest['bytes'] / 1e6:.1f} MB); on the GPU machine: "
            f"bash gpu-check.sh --out gpu-check.json")
        return 0
    except Exception as e:
        log(f"failed: {type(e).__name__}: {e}")
        tail = bp.log_tail(logfile)
        if tail:
            log("export log tail:\n" + tail)
        return 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
