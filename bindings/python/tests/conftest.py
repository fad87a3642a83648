"""Builds the wheel once per test run (maturin, release), installs it into a temporary folder and
imports it from there, so the tests exercise what a user installs; renders two synthetic RGB-D
frames with the engine's own `tapvision synth`."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
BINDINGS = REPO / "bindings" / "python"
WEIGHTS = REPO / "models" / "yolov8n-rubber.safetensors"


@pytest.fixture(scope="session")
def cli() -> Path:
    """The CLI the bindings are compared with: $TAPVISION_BIN, else the release build."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    path = Path(os.environ.get("TAPVISION_BIN", target / "release" / "tapvision"))
    if not path.exists():
        pytest.fail(f"{path} is missing: build it first (cargo build --release)")
    return path


@pytest.fixture(scope="session")
def weights() -> str:
    """The bundled model."""
    return str(WEIGHTS)


@pytest.fixture(scope="session")
def tapvision(tmp_path_factory):
    wheels = tmp_path_factory.mktemp("wheel")
    maturin = Path(sys.executable).parent / "maturin"
    subprocess.run([str(maturin), "build", "--release", "--quiet", "-m", str(BINDINGS / "Cargo.toml"), "-o", str(wheels),
                    "-i", sys.executable], check=True, cwd=REPO)
    (wheel,) = wheels.glob("tapvision-*.whl")
    site = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-compile", "--target", str(site),
                    str(wheel)], check=True)
    sys.path.insert(0, str(site))
    import tapvision as module

    assert Path(module.__file__).is_relative_to(site), module.__file__
    return module


@pytest.fixture(scope="session")
def frames(tmp_path_factory, cli) -> list[Path]:
    """Two held-out synthetic frames at the bundled model's size (the demo's seed)."""
    out = tmp_path_factory.mktemp("synth") / "set"
    subprocess.run([str(cli), "synth", "--out", str(out), "--count", "2", "--seed", "20261214",
                    "--size", "640x360", "--styles", "classic"], check=True, capture_output=True)
    found = sorted(p for p in (out / "frames").iterdir() if p.is_dir())
    assert len(found) == 2
    return found
