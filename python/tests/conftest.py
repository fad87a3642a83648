"""Shared test setup: repository paths, offline ultralytics, a small CPU thread count."""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("YOLO_OFFLINE", "1")  # never try to download fonts/assets in tests
os.environ.setdefault("YOLO_VERBOSE", "False")

import pytest  # noqa: E402
import torch  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))  # for `synthetic`
try:  # the package is normally installed (pip install -e ./python[test]); else use the source tree
    import tapvision_train  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "models"
FIXTURES = REPO / "tests" / "fixtures" / "nn"

torch.set_num_threads(min(2, os.cpu_count() or 1))


@pytest.fixture
def repo() -> Path:
    return REPO


def tapvision_bin() -> Path | None:
    """The engine binary for the parity checks: $TAPVISION_BIN, else the release build in
    $CARGO_TARGET_DIR (cargo's default: target/ in the repository)."""
    env = os.environ.get("TAPVISION_BIN")
    if env:
        return Path(env)
    p = Path(os.environ.get("CARGO_TARGET_DIR") or REPO / "target") / "release" / "tapvision"
    return p if p.exists() else None


# How far a fresh PyTorch run may sit from a committed reference tensor, as a fraction of the
# largest magnitude in that part of the output. PyTorch's CPU kernels sum in an order that depends
# on the processor and the torch version: across machines and torch 2.15/2.16 the parts of the
# fixtures differ by up to 1.4e-5 of their scale. 5e-5 keeps a 3x margin and stays inside the
# engine's own limits (README "Correctness": 0.05 px on boxes of up to ~760 px, 1e-3 on scores
# and protos), so a wrong fixture (another seed, a 1e-2 perturbation) cannot pass.
REFERENCE_RTOL = 5e-5


def export_parts(outputs: dict, nc: int) -> dict:
    """The parts of export-mode outputs that carry different units: boxes (px), class scores,
    mask coefficients (rows of output0) and the protos (output1)."""
    o0 = outputs["output0"]
    parts = {"boxes": o0[:, :4], "scores": o0[:, 4 : 4 + nc], "mask coefficients": o0[:, 4 + nc :]}
    if "output1" in outputs:
        parts["protos"] = outputs["output1"]
    return parts


def reference_mismatches(outputs: dict, reference: dict, nc: int, rtol: float = REFERENCE_RTOL) -> list[str]:
    """Each part of ``outputs`` whose largest difference from ``reference`` exceeds ``rtol`` times the
    part's largest reference magnitude, described; empty when they agree."""
    got, want = export_parts(outputs, nc), export_parts(reference, nc)
    if set(got) != set(want):
        return [f"outputs {sorted(got)} against reference {sorted(want)}"]
    problems = []
    for name, ref in want.items():
        if got[name].shape != ref.shape:
            problems.append(f"{name}: shape {tuple(got[name].shape)} against {tuple(ref.shape)}")
            continue
        delta = (got[name].double() - ref.double()).abs().max().item()
        bound = rtol * ref.double().abs().max().item()
        if not delta <= bound:  # NaN fails too
            problems.append(f"{name}: max |delta| {delta:.3g} > {bound:.3g} ({rtol:g} of the largest value)")
    return problems
