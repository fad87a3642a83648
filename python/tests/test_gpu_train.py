"""scripts/gpu-train-bundle.sh and scripts/gpu-train.sh --dry-run: the GPU training path, taken on
the CPU with a few frames (docs/training-on-a-gpu.md). The bundle is built as for a GPU machine
(stripped engine binary, the pinned ultralytics wheels from PyPI); the dry run installs those
wheels with --no-deps, renders, crops, fine-tunes both runs for two epochs with polars made
unimportable, chooses each run's checkpoint by the engine's pose success (on lavapipe), exports,
and checks that the engine reads what it exported."""

from __future__ import annotations

import json
import os
import lzma
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tapvision_train.weights import load_weights

REPO = Path(__file__).resolve().parents[2]


def sh(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", *args], cwd=REPO, capture_output=True, text=True, timeout=900, **kw)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory) -> Path:
    b = tmp_path_factory.mktemp("gpu-train") / "bundle"
    r = sh("scripts/gpu-train-bundle.sh", str(b))
    assert r.returncode == 0, r.stderr
    return b


def test_bundle_holds_binary_and_pinned_wheels(bundle):
    manifest = json.loads((bundle / "manifest.json").read_text())
    assert manifest["schema"] == "tapvision-gpu-train-bundle/1"
    pins = dict(line.strip().split("==") for line in open(REPO / "python" / "constraints.txt") if "==" in line)
    assert manifest["ultralytics"] == pins["ultralytics"]
    wheels = sorted(p.name for p in (bundle / "wheels").iterdir())
    assert wheels == [f"ultralytics-{pins['ultralytics']}-py3-none-any.whl",
                      f"ultralytics_thop-{pins['ultralytics-thop']}-py3-none-any.whl"]
    with lzma.open(bundle / "tapvision.xz") as f:
        assert f.read(4) == b"\x7fELF"
    # The Vulkan loader, for a GPU machine without one (the engine scores the checkpoints there).
    assert manifest["vulkan_loader"].startswith("libvulkan.so.1")
    assert (bundle / "lib" / "libvulkan.so.1").read_bytes()[:4] == b"\x7fELF"
    # An existing bundle folder is never overwritten.
    r = sh("scripts/gpu-train-bundle.sh", str(bundle))
    assert r.returncode == 2 and "not empty" in r.stderr


def test_dry_run_trains_exports_and_the_engine_reads_it(bundle, tmp_path):
    out = tmp_path / "out"
    bundled, _ = load_weights(REPO / "models" / "yolov8n-rubber.safetensors")
    r = sh("scripts/gpu-train.sh", "--out", str(out), "--bundle", str(bundle), "--dry-run", "--python", sys.executable)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] is True and summary["dry_run"] is True
    assert set(summary["runs"]) == {"styles", "no-background"}
    assert sorted(p.name for p in out.iterdir()) == [
        "gpu-train.log", "results-no-background.csv", "results-styles.csv", "summary.json",
        "yolov8n-rubber-no-background.safetensors", "yolov8n-rubber-styles.safetensors"]
    for name in ("styles", "no-background"):
        w = out / f"yolov8n-rubber-{name}.safetensors"
        tensors, meta = load_weights(w)
        assert json.loads(meta["names"]) == ["tapped_area", "trunk", "start_area", "end_area"]
        assert meta["imgsz"] == "640"  # trained on crops at 96, run by the engine on whole frames at 640
        assert tensors.keys() == bundled.keys()
        assert any(not torch.equal(tensors[k], bundled[k]) for k in bundled)  # the epoch changed it
        assert len((out / f"results-{name}.csv").read_text().splitlines()) == 3  # header and two epochs
    # Each run's checkpoint was chosen by pose success on its selection sets, among best.pt and the
    # later epochs, and the file says which it is.
    assert summary["selection"]["on"] is True and summary["stage_s"]["select"] is not None
    for name, sets in (("styles", ["all", "classic"]), ("no-background", ["background"])):
        run = summary["runs"][name]
        sel = run["selection"]
        assert run["selection_note"] is None and sel["sets"] == sets
        scored = [c for c in sel["candidates"] if c["same_as"] is None]
        assert [c["label"] for c in sel["candidates"]][:1] == [f"{name}/best.pt"]
        assert {c["checkpoint"] for c in sel["candidates"]} <= {"best.pt", "epoch1.pt"}
        chosen = next(c for c in scored if c["label"] == sel["chosen"])
        assert chosen["ts"] == max(c["ts"] for c in scored) and chosen["ta"] == sum(
            summary["selection"]["frames"][k if k in ("all", "classic") else "held_out"] for k in sets)
        assert run["from"] == chosen["checkpoint"]
    assert "chosen: styles/" in (out / "gpu-train.log").read_text()


def test_refusals_and_failures_are_visible(bundle, tmp_path):
    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    r = sh("scripts/gpu-train.sh", "--out", str(used), "--bundle", str(bundle), "--dry-run")
    assert r.returncode == 2 and "not empty" in r.stderr
    assert (used / "keep.txt").read_text() == "mine"
    r = sh("scripts/gpu-train.sh", "--out", str(tmp_path / "o1"), "--bundle", str(tmp_path / "none"), "--dry-run")
    assert r.returncode == 2 and "gpu-train-bundle.sh" in r.stderr
    r = sh("scripts/gpu-train.sh", "--out", str(tmp_path / "o2"), "--bundle", str(bundle), "--runs", "styles,x")
    assert r.returncode == 2 and "unknown run 'x'" in r.stderr
    r = sh("scripts/gpu-train.sh", "--out", str(tmp_path / "o2"), "--bundle", str(bundle), "--held-out", "bak")
    assert r.returncode == 2 and "unknown --held-out family 'bak'" in r.stderr and not (tmp_path / "o2").exists()
    # A binary whose synth fails: the run stops with status 1 and says where.
    broken = tmp_path / "broken"
    shutil.copytree(bundle, broken)
    with lzma.open(broken / "tapvision.xz", "wb") as f:
        f.write(b'#!/bin/sh\n[ "$1" = --version ] && echo "tapvision broken" && exit 0\necho "synth failed" >&2\nexit 3\n')
    out = tmp_path / "o3"
    r = sh("scripts/gpu-train.sh", "--out", str(out), "--bundle", str(broken), "--dry-run", "--python", sys.executable)
    assert r.returncode == 1, r.stdout + r.stderr
    log = (out / "gpu-train.log").read_text()
    assert "rendering the training sets failed" in log and "synth failed" in log


def test_a_run_past_the_deadline_is_stopped_and_its_last_epoch_kept(bundle, tmp_path):
    """A run that would outlast --minutes is stopped 30 s before the deadline; its last checkpoint is
    exported and the engine reads it, and the exit status still says the run did not finish. The
    machine has no Vulkan driver here (no ICD file that loads), as a GPU machine may have none: the
    selection is left out and said so, and training goes on without it."""
    out = tmp_path / "out"
    no_vulkan = {"VK_ICD_FILENAMES": str(tmp_path / "none.json"), "VK_DRIVER_FILES": str(tmp_path / "none.json")}
    r = sh("scripts/gpu-train.sh", "--out", str(out), "--bundle", str(bundle), "--dry-run", "--python", sys.executable,
           "--runs", "styles", "--minutes", "2", env={**os.environ, "DRY_EPOCHS": "1000", **no_vulkan})
    assert r.returncode == 1, r.stdout[-3000:] + r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    why = summary["selection"]["why_not"]
    assert summary["selection"]["on"] is False and why.startswith("the engine found no Vulkan device: error: no GPU adapter")
    assert summary["runs"] == {"styles": {"status": 124, "weights": "yolov8n-rubber-styles.safetensors", "from": "last.pt",
                                          "selection": None, "selection_note": why}}
    assert summary["ok"] is False
    assert "exported its last checkpoint instead" in (out / "gpu-train.log").read_text()
    assert "cannot read" not in (out / "gpu-train.log").read_text()
    assert len((out / "results-styles.csv").read_text().splitlines()) >= 2  # at least one epoch ran
    tensors, meta = load_weights(out / "yolov8n-rubber-styles.safetensors")
    assert json.loads(meta["names"]) == ["tapped_area", "trunk", "start_area", "end_area"]
    assert meta["imgsz"] == "640"


def test_script_family_list_matches_the_engine():
    """scripts/style-families.sh names the engine's style families (src/synth/style.rs), in order:
    a family added there and not here could not be held out."""
    shell = re.search(r'^FAMILIES="([^"]*)"', (REPO / "scripts/style-families.sh").read_text(), re.M).group(1).split()
    rust = re.findall(r'Family::\w+ => "(\w+)"', (REPO / "src/synth/style.rs").read_text())
    assert rust and shell == rust
