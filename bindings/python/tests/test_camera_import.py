"""`tapvision.camera_import` against `tapvision camera import` on the committed calibration
fixtures, the rational model kept whole, and its refusals as ValueError with the CLI's message."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

FIXTURES = Path(__file__).resolve().parents[3] / "tests" / "fixtures" / "cameras"


def fixture(name: str) -> str:
    return str(FIXTURES / name)


def cli_import(cli, tmp_path, *args) -> dict:
    out = tmp_path / "camera.json"
    subprocess.run([str(cli), "camera", "import", *args, "--out", str(out), "--overwrite"], check=True,
                   capture_output=True)
    return json.loads(out.read_text())


CASES = [
    ("ros", dict(color=fixture("ros_color.yaml"), depth=fixture("ros_depth.yaml"),
                 depth_to_color=fixture("depth_to_color.yaml"), depth_unit_mm=0.5),
     ["--color", fixture("ros_color.yaml"), "--depth", fixture("ros_depth.yaml"), "--depth-to-color",
      fixture("depth_to_color.yaml"), "--depth-unit-mm", "0.5"]),
    ("ros", dict(color=fixture("ros_color_rational.yaml"), registered=True),
     ["--color", fixture("ros_color_rational.yaml"), "--registered"]),
    ("open3d", dict(color=fixture("open3d_color.json"), registered=True),
     ["--color", fixture("open3d_color.json"), "--registered"]),
    ("k4a", dict(calibration=fixture("k4a_calibration_rational.json"), depth_mode="wfov2x2binned",
                 color_resolution="720p"),
     ["--calibration", fixture("k4a_calibration_rational.json"), "--depth-mode", "wfov2x2binned",
      "--color-resolution", "720p"]),
    ("realsense", dict(calibration=fixture("realsense.json")), ["--calibration", fixture("realsense.json")]),
]


@pytest.mark.parametrize("source,kwargs,args", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_camera_import_matches_the_cli(tapvision, cli, tmp_path, source, kwargs, args):
    got = tapvision.camera_import(source, **kwargs)
    assert got == cli_import(cli, tmp_path, "--from", source, *args)


def test_rational_model_is_kept_and_the_dict_is_a_camera(tapvision, weights):
    cam = tapvision.camera_import("k4a", calibration=fixture("k4a_calibration_rational.json"))
    # ModelParameters [.., k1, k2, k3, k4, k5, k6, codx, cody, p2, p1] as OpenCV's k1 k2 p1 p2 k3 k4 k5 k6.
    assert cam["color"]["distortion"] == [0.5, -2.6, 0.001, -0.0005, 1.5, 0.4, -2.4, 1.4]
    assert len(cam["depth"]["distortion"]) == 8
    assert (cam["depth"]["width"], cam["depth"]["height"]) == (640, 576)
    ros = tapvision.camera_import("ros", color=fixture("ros_color_rational.yaml"), registered=True)
    assert ros["registered"] is True and len(ros["color"]["distortion"]) == 8
    tapvision.Pipeline(weights, cam)  # what the other bindings take


def refused(call, match: str) -> None:
    """`call` raises ValueError matching `match`, in one line."""
    with pytest.raises(ValueError, match=match) as e:
        call()
    assert "\n" not in str(e.value), e.value


def test_camera_import_errors_are_value_errors(tapvision, tmp_path):
    imp = tapvision.camera_import
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(fixture("ros_color.yaml")).read_text().replace("image_height: 480\n", ""))
    refused(lambda: imp("ros", color=str(bad), registered=True), r"bad\.yaml: missing field `image_height`")
    five = tmp_path / "five.yaml"
    five.write_text(Path(fixture("ros_color.yaml")).read_text().replace("plumb_bob", "rational_polynomial"))
    refused(lambda: imp("ros", color=str(five), registered=True),
            "must hold 8 numbers for distortion_model rational_polynomial, got 5")
    pole = tmp_path / "pole.yaml"
    pole.write_text(Path(fixture("ros_color_rational.yaml")).read_text().replace("1.5, 0.4, -2.4, 1.4", "0, -2, 0, 0"))
    refused(lambda: imp("ros", color=str(pole), registered=True), r"pole\.yaml: .*denominator.*cannot be inverted")
    refused(lambda: imp("kinect", color=fixture("ros_color.yaml")),
            "source `kinect` is not one of ros, open3d, k4a, realsense")
    refused(lambda: imp("ros", color=fixture("ros_color.yaml")), r"source ros needs depth \(or registered=True\)")
    refused(lambda: imp("k4a", color=fixture("ros_color.yaml"), calibration=fixture("k4a_calibration.json")),
            "source k4a does not take color")
    refused(lambda: imp("k4a", calibration=fixture("k4a_calibration.json"), depth_mode="nfov"),
            "depth mode `nfov` is not one of")
    refused(lambda: imp("ros", color=fixture("ros_color.yaml"), registered=True, depth_unit_mm=0.0), "depth_unit_mm")
