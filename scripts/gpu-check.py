#!/usr/bin/env python3
"""The Python half of scripts/gpu-check.sh (issue #17): the peers' timings and the one JSON.

Subcommands (gpu-check.sh calls them, each under its own timeout; see docs/benchmarks.md, "GPU check"):

  ncnn     --bundle B --size HxW --mode fp16|fp32 --runs N --warmup W --lib DIR --out F
           ncnn Vulkan on the bundle's param/bin for that size. fp16 = ncnn's default options
           (fp16 packed/storage/arithmetic where the device has them), fp32 = those three off.
  torch    --bundle B --size HxW --precision fp32|fp16 [--format auto] --runs N --warmup W --out F
           the bundle's TorchScript on CUDA, run op by op (torch.jit.optimized_execution(False):
           no fusion, eager semantics), or its torch.export program where torch.jit is missing;
           fp16 = module and input .half(); without CUDA: "skipped", and one CPU run (fp16 at
           128x160) so that the code path is exercised.
  assemble --work W --bundle B --out F
           every step's record under W/steps into one JSON with a summary and the targets.

Needs only the standard library, numpy, torch (for torch) and ncnn (for ncnn; gpu-check.sh puts the
bundled wheel on sys.path through --lib). The timing and ncnn helpers are scripts/bench-peers.py's
(time_runs, stats, NcnnRunner), imported from the file next to this one; importing it loads
nothing but the standard library.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import platform
import re
import statistics
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCHEMA = "tapvision-gpu-check/1"


def load_bench_peers():
    spec = importlib.util.spec_from_file_location("bench_peers", HERE / "bench-peers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def write(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc, indent=2) + "\n")


def parse_size(text: str) -> tuple[int, int]:
    h, w = (int(v) for v in text.lower().split("x"))
    return h, w


def input_tensor(size, seed: int = 0):
    """The timed input: uniform in [0, 1) as bench-peers uses (the speed does not depend on it)."""
    import numpy as np

    return np.random.default_rng(seed).random((1, 3, *size), dtype=np.float32)


# ----------------------------------------------------------------------------------------------
# ncnn Vulkan


def cmd_ncnn(args) -> int:
    res = {"runtime": "ncnn-vulkan", "size": list(parse_size(args.size)), "mode": args.mode}
    try:
        if args.lib:
            sys.path.insert(0, args.lib)
        import ncnn

        res["ncnn_version"] = str(ncnn.__version__)
        res["ncnn_from"] = str(Path(ncnn.__file__).resolve().parent)
        bp = load_bench_peers()
        count = ncnn.get_gpu_count()
        if count < 1:
            raise RuntimeError("ncnn finds no Vulkan device")
        dev = ncnn.get_default_gpu_index()
        res["vulkan_devices"] = [ncnn.get_gpu_info(i).device_name() for i in range(count)]
        res["vulkan_device"] = res["vulkan_devices"][dev]
        size = tuple(res["size"])
        tag = f"{size[0]}x{size[1]}"
        model_dir = Path(args.bundle) / "ncnn" / tag
        if not model_dir.is_dir():
            raise RuntimeError(f"the bundle has no ncnn model for {tag}")
        x = input_tensor(size)
        runner = bp.NcnnRunner(model_dir, True, args.threads, dev, args.mode == "fp32")
        try:
            o = runner.net.opt
            res["options"] = {k: bool(getattr(o, k)) for k in (
                "use_vulkan_compute", "use_fp16_packed", "use_fp16_storage", "use_fp16_arithmetic",
                "use_int8_storage", "use_packing_layout") if hasattr(o, k)}
            res["options"]["num_threads"] = int(o.num_threads)
            t0 = time.perf_counter()
            runner(x[0])
            res["first_run_ms"] = round((time.perf_counter() - t0) * 1e3, 3)  # pipeline compile
            timing, _ = bp.time_runs(lambda: runner(x[0]), args.warmup, args.runs)
        finally:
            runner.close()
        res.update(timing)
        res["timed"] = "wall clock around one extractor: input upload, forward, download of both outputs"
        res["warmup"], res["runs"] = args.warmup, args.runs
        with contextlib.suppress(Exception):
            ncnn.destroy_gpu_instance()
    except Exception as e:
        res["error"] = f"{type(e).__name__}: {e}"
        res["traceback"] = traceback.format_exc(limit=4)
    write(Path(args.out), res)
    return 1 if "error" in res else 0


# ----------------------------------------------------------------------------------------------
# PyTorch eager (the TorchScript run without graph optimisation)


def torch_time(torch, module, x, warmup: int, runs: int, cuda: bool) -> dict:
    def sync():
        if cuda:
            torch.cuda.synchronize()

    with torch.inference_mode():
        for _ in range(warmup):
            module(x)
        sync()
        times = []
        for _ in range(runs):
            sync()
            t0 = time.perf_counter()
            module(x)
            sync()
            times.append((time.perf_counter() - t0) * 1e3)
    return times


def load_torch_module(torch, bundle: Path, fmt: str, dev, res: dict):
    """The bundle's model as a torch module on dev: the TorchScript (torch.jit.load) where torch.jit
    is there, else (or when it fails to load, with --format auto) the torch.export program moved to
    dev with move_to_device_pass (its graph names the CPU it was exported on)."""
    ts = bundle / "torch" / "yolov8n-rubber.torchscript"
    pt2 = bundle / "torch" / "yolov8n-rubber.pt2"
    if fmt in ("auto", "torchscript") and hasattr(torch, "jit") and hasattr(torch.jit, "load") and ts.exists():
        try:
            res["format"] = "torchscript"
            return torch.jit.load(str(ts), map_location=dev).eval()
        except Exception as e:
            if fmt == "torchscript" or not pt2.exists():
                raise
            res["torchscript_error"] = f"{type(e).__name__}: {e}"
    if not pt2.exists():
        raise RuntimeError(f"no usable model: torch.jit.load is {'missing' if not hasattr(torch.jit, 'load') else 'there'}"
                           f" and the bundle has no {pt2.name}")
    from torch.export.passes import move_to_device_pass

    res["format"] = "torch.export"
    ep = torch.export.load(str(pt2))
    if dev.type != "cpu":
        ep = move_to_device_pass(ep, dev)
    return ep.module()


def cmd_torch(args) -> int:
    size = parse_size(args.size)
    res = {"runtime": "torch", "size": list(size), "precision": args.precision}
    try:
        import torch

        bp = load_bench_peers()
        res["torch_version"] = torch.__version__
        res["cuda_build"] = torch.version.cuda
        cuda = torch.cuda.is_available()
        if cuda:
            dev = torch.device("cuda")
            res["device"] = torch.cuda.get_device_name(0)
            res["cudnn_benchmark"] = bool(torch.backends.cudnn.benchmark)
            res["tf32_matmul"] = bool(torch.backends.cuda.matmul.allow_tf32)
            res["tf32_cudnn"] = bool(torch.backends.cudnn.allow_tf32)
            runs, warmup = args.runs, args.warmup
        else:
            res["skipped"] = "no CUDA"
            dev = torch.device("cpu")
            torch.set_num_threads(max(1, min(4, os.cpu_count() or 1)))
            if args.precision == "fp16":  # fp16 convolutions on a CPU are slow: a small input will do
                size = (128, 160)
            res["cpu_fallback"] = {"note": f"CPU {args.precision} at {size[0]}x{size[1]}, 1 run, no warm-up: "
                                           "exercises the code path, not a figure"}
            runs, warmup = 1, 0
        x_np = input_tensor(size)
        no_opt = getattr(torch.jit, "optimized_execution", None) if hasattr(torch, "jit") else None
        with (no_opt(False) if no_opt else contextlib.nullcontext()):  # op by op, no fusion: eager semantics
            m = load_torch_module(torch, Path(args.bundle), args.format, dev, res)
            x = torch.from_numpy(x_np).to(dev)
            if args.precision == "fp16":
                m, x = m.half(), x.half()
            t0 = time.perf_counter()
            with torch.inference_mode():
                pred, protos = m(x)
            if cuda:
                torch.cuda.synchronize()
            first = round((time.perf_counter() - t0) * 1e3, 3)
            out_dtypes = [str(pred.dtype), str(protos.dtype)]
            times = torch_time(torch, m, x, warmup, runs, cuda)

            def with_copies():  # the same with the host copies ncnn's figure includes
                xi = torch.from_numpy(x_np).to(dev)
                xi = xi.half() if args.precision == "fp16" else xi
                with torch.inference_mode():
                    p, q = m(xi)
                return p.float().cpu().numpy(), q.float().cpu().numpy()

            copies, _ = bp.time_runs(with_copies, min(warmup, 1), runs)
        timing = bp.stats(times)
        target = res["cpu_fallback"] if not cuda else res
        target.update(timing)
        target["first_run_ms"] = first
        target["output_dtypes"] = out_dtypes
        target["with_host_copies"] = {k: copies[k] for k in ("median_ms", "min_ms", "max_ms")}
        target["warmup"], target["runs"] = warmup, runs
        res["timed"] = ("forward on a device-resident input, torch.cuda.synchronize() before and after; "
                        "with_host_copies adds the numpy upload and both outputs' download")
        res["mode"] = (f"{res.get('format')} of the fused model, run op by op (TorchScript under "
                       "optimized_execution(False); a torch.export program as its GraphModule)")
    except Exception as e:
        res["error"] = f"{type(e).__name__}: {e}"
        res["traceback"] = traceback.format_exc(limit=4)
    write(Path(args.out), res)
    return 1 if "error" in res else 0


# ----------------------------------------------------------------------------------------------
# assembling the JSON


def read(p: Path) -> str:
    with contextlib.suppress(OSError):
        return p.read_text(errors="replace")
    return ""


def last_line(text: str) -> str:
    lines = [l for l in text.strip().splitlines() if l.strip()]
    return lines[-1] if lines else ""


def machine() -> dict:
    cpu = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    load = []
    with contextlib.suppress(OSError):
        load = [round(v, 2) for v in os.getloadavg()]
    mem = None
    with contextlib.suppress(OSError, ValueError, IndexError):
        mem = round(int(Path("/proc/meminfo").read_text().split()[1]) / 1048576, 1)
    return {"hostname": platform.node(), "platform": platform.platform(), "python": platform.python_version(),
            "cpu_model": cpu, "cpu_count": os.cpu_count(), "cpu_usable": usable, "mem_gib": mem,
            "load_at_end": load}


def med(values):
    values = [v for v in values if isinstance(v, (int, float))]
    return round(statistics.median(values), 3) if values else None


DETECT_LINE = re.compile(r"median ms per stage: (?P<stages>.*?) \(total (?P<total>[0-9.]+)\)")


def parse_detect(text: str) -> dict:
    m = DETECT_LINE.search(text)
    if not m:
        return {"error": "no 'median ms per stage' line in detect's output"}
    stages = {}
    for part in m.group("stages").split(","):
        name, _, val = part.strip().rpartition(" ")
        with contextlib.suppress(ValueError):
            stages[name] = float(val)
    return {"median_ms_per_stage": stages, "median_total_ms": float(m.group("total")), "line": m.group(0)}


def parse_pose(out_dir: Path) -> dict:
    summary = {}
    with contextlib.suppress(OSError, ValueError):
        summary = json.loads((out_dir / "summary.json").read_text())
    frames = []
    for r in summary.get("results", []):
        t = {}
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            t = json.loads((out_dir / r["frame"] / "poses.json").read_text()).get("timing_ms") or {}
        frames.append({"frame": r.get("frame"), "status": r.get("status"), "poses": r.get("poses"), "timing_ms": t})
    if not frames:
        return {"error": f"no summary.json with results in {out_dir.name}"}
    steady = frames[1:] or frames  # the first frame carries the engine's start-up (pipelines, uploads)
    stages = sorted({k for f in frames for k in f["timing_ms"]})
    per_stage = {k: med([f["timing_ms"].get(k) for f in steady]) for k in stages}
    whole = [f["timing_ms"].get("total", 0) + f["timing_ms"].get("detection", 0) for f in steady if f["timing_ms"]]
    return {
        "frames": len(frames), "ok": summary.get("ok"), "steady_frames": len(steady),
        "steady_median_ms_per_stage": per_stage,
        "steady_median_frame_ms": med(whole),
        "first_frame_timing_ms": frames[0]["timing_ms"],
        "per_frame": frames,
        "note": "timing_ms.total is the pose stages; the frame is detection + total; steady = frames after the first",
    }


def step_records(work: Path) -> list[dict]:
    out = []
    for d in sorted((work / "steps").iterdir()) if (work / "steps").is_dir() else []:
        meta = {}
        with contextlib.suppress(OSError, ValueError):
            meta = json.loads(read(d / "meta.json"))
        rec = {"name": d.name.split("-", 1)[-1], **meta}
        rc = read(d / "rc").strip()
        rec["exit_status"] = int(rc) if rc.lstrip("-").isdigit() else None
        wall = read(d / "wall_s").strip()
        rec["wall_s"] = float(wall) if wall else None
        rec["_dir"] = d
        out.append(rec)
    return out


def finish(rec: dict) -> dict:
    """Status and error string of one step from its exit status and outputs."""
    d = rec.pop("_dir")
    stderr, stdout = read(d / "stderr"), read(d / "stdout")
    rc = rec["exit_status"]
    if rec.get("skipped"):
        rec["status"] = "skipped"
    elif rc == 0:
        rec["status"] = "ok"
    elif rc in (124, 137):
        rec["status"] = "timeout"
        rec["error"] = f"ran past its {rec.get('timeout_s')} s timeout"
    else:
        rec["status"] = "failed"
        rec["error"] = last_line(stderr) or last_line(stdout) or f"exit status {rc}"
    result = {}
    with contextlib.suppress(OSError, ValueError):
        result = json.loads(read(d / "result.json"))
    kind = rec.get("kind")
    if kind == "bench":
        with contextlib.suppress(ValueError):
            result = json.loads(stdout)
        if rec.get("fallback"):
            rec["note"] = rec["fallback"]
    elif kind == "detect":
        result = parse_detect(stderr + "\n" + stdout)
    elif kind == "pose":
        result = parse_pose(Path(rec["out_dir"]))
        rec.pop("out_dir", None)
        if rc == 2:  # the run worked, some frames have no poses: still a timing
            rec["status"], rec["note"] = "ok", "exit 2: some frames failed (see per_frame)"
            rec.pop("error", None)
    elif kind == "text":
        result = {"stdout": stdout.strip()[:4000]}
    if result:
        rec["result"] = result
    if kind in ("ncnn", "torch") and result.get("error") and rec["status"] == "failed":
        rec["error"] = result["error"]
    if kind in ("ncnn", "torch") and rc in (134, 139) and not result.get("error") and \
            (result.get("median_ms") or result.get("skipped")):
        # a driver that crashes the process at exit, after the figure was written
        rec["status"], rec["note"] = "ok", f"exit {rc} after writing its result (a crash at exit)"
        rec.pop("error", None)
    if kind == "torch" and result.get("skipped") and rec["status"] == "ok":
        rec["status"] = "skipped"
        rec["skipped"] = result["skipped"]
    if rec["status"] == "ok" and kind in ("bench", "ncnn", "torch") and not result.get("median_ms") \
            and not result.get("cpu_fallback"):
        rec["status"], rec["error"] = "failed", "no median_ms in its output"
    if rec["status"] != "ok" and stderr.strip():
        rec["stderr_tail"] = "\n".join(stderr.strip().splitlines()[-8:])
    return rec


def summary_of(steps: list[dict]) -> dict:
    def ms(kind, size, **match):
        for s in steps:
            if s.get("kind") == kind and s.get("size") == size and s["status"] == "ok" and \
                    all(s.get(k) == v for k, v in match.items()):
                v = s.get("result", {}).get("median_ms")
                return round(v, 3) if isinstance(v, (int, float)) else None
        return None

    def best(*vals):
        vals = [v for v in vals if v is not None]
        return min(vals) if vals else None

    def ratio(a, b):
        return round(a / b, 3) if a is not None and b else None

    out = {}
    for size in ("640x640", "384x640"):
        out[f"rubber_{size}_ms"] = {
            "tapvision_f32": ms("bench", size, precision="f32"),
            "tapvision_f16": ms("bench", size, precision="f16"),
            "ncnn_vulkan": ms("ncnn", size, precision="fp16"),
            "ncnn_vulkan_fp32": ms("ncnn", size, precision="fp32"),
            "torch_cuda_fp32": ms("torch", size, precision="fp32"),
            "torch_cuda_fp16": ms("torch", size, precision="fp16"),
        }
    r = out["rubber_640x640_ms"]
    tap = best(r["tapvision_f32"], r["tapvision_f16"])
    ncnn = best(r["ncnn_vulkan"], r["ncnn_vulkan_fp32"])
    torch = best(r["torch_cuda_fp32"], r["torch_cuda_fp16"])
    out["ratios_640x640"] = {
        "tapvision_best_over_ncnn_vulkan_best": ratio(tap, ncnn),
        "tapvision_best_over_torch_cuda_best": ratio(tap, torch),
        "tapvision_f32_over_ncnn_vulkan_fp32": ratio(r["tapvision_f32"], r["ncnn_vulkan_fp32"]),
        "tapvision_f16_over_ncnn_vulkan": ratio(r["tapvision_f16"], r["ncnn_vulkan"]),
        "tapvision_f32_over_torch_cuda_fp32": ratio(r["tapvision_f32"], r["torch_cuda_fp32"]),
        "tapvision_f16_over_torch_cuda_fp16": ratio(r["tapvision_f16"], r["torch_cuda_fp16"]),
        "note": "< 1: tapvision is faster",
    }
    whole = next((s for s in steps if s.get("name") == "pose-whole" and s["status"] == "ok"), {})
    geom = next((s for s in steps if s.get("name") == "pose-geometry" and s["status"] == "ok"), {})
    det = next((s for s in steps if s.get("name") == "detect" and s["status"] == "ok"), {})
    wr = whole.get("result", {})
    out["whole_frame"] = {
        "steady_median_ms": wr.get("steady_median_frame_ms"),
        "detection_ms": (wr.get("steady_median_ms_per_stage") or {}).get("detection"),
        "pose_stages_ms": (wr.get("steady_median_ms_per_stage") or {}).get("total"),
        "detect_command_median_ms": det.get("result", {}).get("median_total_ms"),
        "pose_geometry_command_median_ms": (geom.get("result", {}).get("steady_median_ms_per_stage") or {}).get("total"),
        "pose_process_wall_s": whole.get("wall_s"),
        "frames": wr.get("frames"),
    }
    adapters = {s["result"].get("adapter") for s in steps if s.get("kind") == "bench" and s.get("result", {}).get("adapter")}
    adapter = sorted(a for a in adapters if a)
    gpu_name = adapter[0] if adapter else None
    software = bool(gpu_name) and any(w in gpu_name.lower() for w in ("llvmpipe", "lavapipe", "swiftshader", "(cpu"))
    h100 = bool(gpu_name) and "h100" in gpu_name.lower()
    wf = out["whole_frame"]["steady_median_ms"]
    out["device"] = {"tapvision_adapter": gpu_name, "software_vulkan": software, "h100": h100}
    out["targets"] = {
        "tapvision_faster_than_ncnn_vulkan_640": (tap < ncnn) if tap is not None and ncnn is not None else None,
        "tapvision_faster_than_torch_cuda_eager_640": (tap < torch) if tap is not None and torch is not None else None,
        "forward_640_le_2ms_on_h100": (tap <= 2.0) if tap is not None and h100 else None,
        "whole_frame_le_10ms": (wf <= 10.0) if wf is not None else None,
        "definitions": "best = the faster of a runtime's precisions; the 2 ms target is null unless the adapter "
                       "is an H100; on a software Vulkan device (software_vulkan) the booleans say nothing "
                       "about a GPU",
    }
    return out


def cmd_assemble(args) -> int:
    work = Path(args.work)
    settings = {}
    with contextlib.suppress(OSError, ValueError):
        settings = json.loads(read(work / "settings.json"))
    manifest = {}
    with contextlib.suppress(OSError, ValueError):
        manifest = json.loads(read(Path(args.bundle) / "manifest.json"))
    steps = [finish(r) for r in step_records(work)]
    # a required step counts as failed unless it ran, or was skipped for a reason of the machine
    # (no CUDA); one the time budget left out did not run
    failed_required = [s["name"] for s in steps if s.get("required") and not (
        s["status"] == "ok" or (s["status"] == "skipped" and s.get("skipped") != "time budget spent"))]
    info = {s["name"]: s.get("result", {}).get("stdout") for s in steps if s.get("kind") == "text"}
    doc = {
        "schema": SCHEMA,
        "date_utc": settings.get("started_utc"),
        "settings": settings,
        "bundle": {k: manifest.get(k) for k in ("schema", "built_utc", "source_commit", "versions", "weights",
                                                 "agreement", "tapvision") if k in manifest},
        "machine": {**machine(), "load_at_start": settings.get("load_at_start"),
                    "nvidia_smi": info.get("nvidia-smi"), "tapvision_version": info.get("tapvision-version"),
                    "python_packages": info.get("python-version")},
        "summary": summary_of(steps),
        "failed_required_steps": failed_required,
        "steps": steps,
    }
    if isinstance(doc["bundle"].get("agreement"), dict):
        doc["bundle"]["agreement"] = {k: doc["bundle"]["agreement"].get(k) for k in ("reference", "ok")}
    doc["summary"]["failed_required_steps"] = failed_required
    doc["summary"]["total_wall_s"] = settings.get("elapsed_s")
    write(Path(args.out), doc)
    return 1 if failed_required else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="gpu-check.sh's Python steps")
    sub = ap.add_subparsers(dest="cmd", required=True)
    n = sub.add_parser("ncnn")
    t = sub.add_parser("torch")
    for p in (n, t):
        p.add_argument("--bundle", required=True)
        p.add_argument("--size", required=True)
        p.add_argument("--runs", type=int, default=20)
        p.add_argument("--warmup", type=int, default=5)
        p.add_argument("--out", required=True)
    n.add_argument("--mode", choices=("fp16", "fp32"), default="fp16")
    n.add_argument("--threads", type=int, default=4)
    n.add_argument("--lib", default=None, help="folder with the unpacked ncnn wheel (put first on sys.path)")
    t.add_argument("--precision", choices=("fp32", "fp16"), default="fp32")
    t.add_argument("--format", choices=("auto", "torchscript", "export"), default="auto",
                   help="auto: TorchScript where torch.jit can load it, else the torch.export program")
    a = sub.add_parser("assemble")
    a.add_argument("--work", required=True)
    a.add_argument("--bundle", required=True)
    a.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    return {"ncnn": cmd_ncnn, "torch": cmd_torch, "assemble": cmd_assemble}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
