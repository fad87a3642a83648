"""scripts/gpu-check.py assemble: the one JSON from step records as scripts/gpu-check.sh writes them
(no GPU, no binary: hand-made records of each kind, milliseconds to run)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def load():
    spec = importlib.util.spec_from_file_location("gpu_check", REPO / "scripts" / "gpu-check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def step(work: Path, n: int, name: str, meta: dict, rc=0, stdout="", stderr="", result=None):
    d = work / "steps" / f"{n:02d}-{name}"
    d.mkdir(parents=True)
    (d / "meta.json").write_text(json.dumps(meta))
    if rc is not None:
        (d / "rc").write_text(f"{rc}\n")
    (d / "wall_s").write_text("1.5\n")
    (d / "stdout").write_text(stdout)
    (d / "stderr").write_text(stderr)
    if result is not None:
        (d / "result.json").write_text(json.dumps(result))


def pose_out(root: Path, frames: list[dict]) -> None:
    root.mkdir()
    results = []
    for i, t in enumerate(frames):
        name = f"{i:06d}"
        (root / name).mkdir()
        (root / name / "poses.json").write_text(json.dumps({"timing_ms": t}))
        results.append({"frame": name, "status": "ok", "reason": None, "poses": 3})
    (root / "summary.json").write_text(json.dumps({"frames": len(frames), "ok": len(frames), "results": results}))


def test_assemble_summary_targets_and_failures(tmp_path):
    gc = load()
    work, bundle = tmp_path / "work", tmp_path / "bundle"
    bundle.mkdir()
    (bundle / "manifest.json").write_text(json.dumps({"schema": "tapvision-gpu-bundle/1"}))
    work.mkdir()
    (work / "settings.json").write_text(json.dumps({"started_utc": "2026-12-20T00:00:00Z", "elapsed_s": 3}))
    adapter = "NVIDIA H100 80GB HBM3 (DiscreteGpu, Vulkan)"
    bench = lambda ms: json.dumps({"adapter": adapter, "median_ms": ms, "min_ms": ms, "max_ms": ms})  # noqa: E731
    s = "640x640"
    step(work, 1, "tapvision-version", {"kind": "text", "required": True}, stdout="tapvision 0.1.0\n")
    step(work, 2, f"tapvision-{s}-f32", {"kind": "bench", "required": True, "size": s, "precision": "f32"},
         stdout=bench(1.8))
    step(work, 3, f"tapvision-{s}-f16", {"kind": "bench", "required": True, "size": s, "precision": "f16"},
         rc=1, stderr="error: unexpected argument '--precision' found (see --help)\n")
    step(work, 4, f"ncnn-vulkan-{s}-fp16", {"kind": "ncnn", "required": True, "size": s, "precision": "fp16"},
         result={"median_ms": 3.0})
    step(work, 5, f"torch-{s}-fp32", {"kind": "torch", "required": True, "size": s, "precision": "fp32"},
         result={"median_ms": 4.0})
    step(work, 6, f"torch-{s}-fp16", {"kind": "torch", "required": True, "size": s, "precision": "fp16"},
         rc=124, stderr="")
    step(work, 7, "detect", {"kind": "detect", "required": True},
         stderr="6 images, 40 detections; median ms per stage: pre-process 0.5, forward 1.2, decode+NMS 0.1, "
                "masks 0.4 (total 2.2) → out\n")
    pose_out(work / "pose-whole", [{"detection": 900.0, "total": 100.0},
                                   {"detection": 2.0, "skeleton": 1.0, "total": 5.0},
                                   {"detection": 3.0, "skeleton": 1.0, "total": 6.0}])
    step(work, 8, "pose-whole", {"kind": "pose", "required": True, "out_dir": str(work / "pose-whole")}, rc=2)
    step(work, 9, "torch-384x640-fp16", {"kind": "torch", "required": False, "size": "384x640",
                                         "precision": "fp16", "skipped": "time budget spent"}, rc=None)
    step(work, 10, "ncnn-vulkan-384x640-fp32", {"kind": "ncnn", "required": True, "size": "384x640",
                                                "precision": "fp32", "skipped": "time budget spent"}, rc=None)
    step(work, 11, "torch-384x640-fp32", {"kind": "torch", "required": True, "size": "384x640",
                                          "precision": "fp32"}, result={"skipped": "no CUDA", "cpu_fallback": {}})
    step(work, 12, "ncnn-vulkan-384x640-fp16", {"kind": "ncnn", "required": True, "size": "384x640",
                                                "precision": "fp16"}, rc=139, result={"median_ms": 2.5})
    out = tmp_path / "result.json"
    assert gc.main(["assemble", "--work", str(work), "--bundle", str(bundle), "--out", str(out)]) == 1

    doc = json.loads(out.read_text())
    assert doc["schema"] == "tapvision-gpu-check/1"
    summ = doc["summary"]
    r = summ["rubber_640x640_ms"]
    assert (r["tapvision_f32"], r["tapvision_f16"], r["ncnn_vulkan"], r["torch_cuda_fp32"]) == (1.8, None, 3.0, 4.0)
    assert summ["ratios_640x640"]["tapvision_best_over_ncnn_vulkan_best"] == 0.6
    assert summ["whole_frame"]["steady_median_ms"] == 8.0  # frames 2 and 3: 7 and 9 ms
    assert summ["whole_frame"]["detect_command_median_ms"] == 2.2
    t = summ["targets"]
    assert t["tapvision_faster_than_ncnn_vulkan_640"] is True
    assert t["tapvision_faster_than_torch_cuda_eager_640"] is True
    assert t["forward_640_le_2ms_on_h100"] is True
    assert t["whole_frame_le_10ms"] is True
    assert summ["device"]["h100"] and not summ["device"]["software_vulkan"]
    assert doc["failed_required_steps"] == [f"tapvision-{s}-f16", f"torch-{s}-fp16", "ncnn-vulkan-384x640-fp32"]
    assert summ["rubber_384x640_ms"]["ncnn_vulkan"] == 2.5
    by = {st["name"]: st for st in doc["steps"]}
    assert by[f"tapvision-{s}-f16"]["error"].startswith("error: unexpected argument")
    assert by[f"torch-{s}-fp16"]["status"] == "timeout"
    assert by["pose-whole"]["status"] == "ok" and by["pose-whole"]["result"]["steady_frames"] == 2
    assert by["torch-384x640-fp16"]["status"] == "skipped"
    assert by["torch-384x640-fp32"]["status"] == "skipped" and by["torch-384x640-fp32"]["skipped"] == "no CUDA"
    assert by["ncnn-vulkan-384x640-fp16"]["status"] == "ok" and "crash at exit" in by["ncnn-vulkan-384x640-fp16"]["note"]
    assert by["detect"]["result"]["median_ms_per_stage"]["decode+NMS"] == 0.1
