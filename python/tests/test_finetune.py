"""`tapvision_train finetune` end to end: a tiny "foreign" set rendered by the engine in other
styles than the bundled model's (`synth --styles background,marks`), one epoch from the bundled
weights on the CPU, export, then `tapvision eval --weights` and `tapvision info` on the result.
Plus the defaults, the fliplr and class-name refusals, and the blur/noise augmentation."""

from __future__ import annotations

import json
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml
from conftest import MODELS, tapvision_bin

from tapvision_train import augment, finetune as ft
from tapvision_train.augment import BlurNoise, add_blur_noise
from tapvision_train.cli import build_parser, main
from tapvision_train.export import RUN_IMGSZ_KEY
from tapvision_train.weights import load_weights

BUNDLED = MODELS / "yolov8n-rubber.safetensors"


def _exe():
    exe = tapvision_bin()
    if exe is None or not exe.exists():
        pytest.fail("the engine binary is needed (cargo build --release, or set TAPVISION_BIN)")
    return exe


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    exe = _exe()
    root = tmp_path_factory.mktemp("finetune")
    data = root / "foreign"
    subprocess.run([str(exe), "synth", "--out", str(data), "--count", "4", "--seed", "9", "--size", "320x192",
                    "--styles", "background,marks", "--split", "0.5", "--threads", "1"],
                   check=True, capture_output=True)
    out = root / "my.safetensors"
    calls = []
    original = augment.add_blur_noise

    def recording(transforms, blur, noise):
        original(transforms, blur, noise)
        calls.append((blur, noise, [type(t).__name__ for t in transforms.transforms]))

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("tapvision_train.train.add_blur_noise", recording)
        rc = main(["finetune", "--data", str(data / "data.yaml"), "--epochs", "1", "--imgsz", "192", "--batch", "2",
                   "--workers", "0", "--device", "cpu", "--no-plots", "--seed", "0", "--project", str(root / "runs"),
                   "--name", "ft", "--exist-ok", "--export", str(out), "amp=False"])
    assert rc == 0
    return exe, data, root / "runs" / "ft", out, calls


def test_finetune_trains_exports_and_the_engine_evaluates_it(tuned, tmp_path):
    exe, data, run, out, calls = tuned
    args = yaml.safe_load((run / "args.yaml").read_text())
    assert (args["fliplr"], args["mosaic"], args["lr0"], args["patience"], args["epochs"]) == (0.0, 0.0, 0.002, 15, 1)
    assert args["overlap_mask"] is False and args["mask_ratio"] == 2  # as `train`: one mask per instance
    # blur and noise sit on the training set, just before Format
    assert calls and calls[0][:2] == (0.1, 0.1) and calls[0][2][-2:] == ["BlurNoise", "Format"]
    # the exported file starts from the bundled model and training moved it
    before, _ = load_weights(BUNDLED)
    after, meta = load_weights(out)
    # trained at imgsz 192, but written with the start weights' size: the engine runs frames at 640
    assert set(after) == set(before) and meta["imgsz"] == "640"
    assert json.loads(meta["names"]) == ["tapped_area", "trunk", "start_area", "end_area"]
    changed = [k for k in before if before[k].is_floating_point() and not torch.equal(before[k], after[k])]
    assert "model.0.conv.weight" in changed, changed[:5]
    # it loads in the engine ...
    r = subprocess.run([str(exe), "info", "--weights", str(out)], capture_output=True, text=True)
    assert r.returncode == 0 and "3018864 parameters" in r.stdout, r.stderr
    # ... and `tapvision eval` scores it on all four frames, every class with ground truth
    ev = tmp_path / "eval"
    r = subprocess.run([str(exe), "eval", "--data", str(data), "--split", "all", "--weights", str(out), "--out",
                        str(ev)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    group = json.loads((ev / "metrics.json").read_text())["detection"]["groups"][0]
    assert group["images"] == 4
    for kind in ("box", "mask"):
        classes = {c["class_id"]: c for c in group[kind]["classes"]}
        assert sorted(classes) == [0, 1, 2, 3]
        assert all(c["n_gt"] >= 1 and 0.0 <= c["ap50"] <= 1.0 for c in classes.values()), classes


def test_the_run_checkpoints_export_at_the_run_size(tuned, tmp_path):
    # `export best.pt` without --imgsz, as a user re-exports a fine-tuned run: the size finetune
    # recorded (the start weights' 640), not the training size (192)
    _, _, run, _, _ = tuned
    for pt in ("best.pt", "last.pt"):
        assert torch.load(run / "weights" / pt, weights_only=False)[RUN_IMGSZ_KEY] == 640
    out = tmp_path / "again.safetensors"
    assert main(["export", str(run / "weights" / "best.pt"), str(out)]) == 0
    assert load_weights(out)[1]["imgsz"] == "640"
    assert main(["export", str(run / "weights" / "best.pt"), str(tmp_path / "x.safetensors"), "--imgsz", "320"]) == 0
    assert load_weights(tmp_path / "x.safetensors")[1]["imgsz"] == "320"


def test_fliplr_is_refused_in_one_line(capsys):
    assert main(["finetune", "--data", "nowhere.yaml", "fliplr=0.5"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("error: fliplr=0.5 refused") and "start and end" in err
    with pytest.raises(ft.FinetuneError, match="fliplr"):
        ft.finetune("nowhere.yaml", fliplr=1.0)


def test_class_names_must_be_the_weights(tmp_path, capsys):
    data = tmp_path / "data.yaml"
    data.write_text("train: images/train\nval: images/val\nnames:\n  0: trunk\n  1: tapped_area\n")
    assert main(["finetune", "--data", str(data)]) == 1
    assert "same order" in capsys.readouterr().err


def test_defaults_are_the_help_and_reach_training(tmp_path, monkeypatch, capsys):
    a = build_parser().parse_args(["finetune", "--data", "d.yaml"])
    assert (a.epochs, a.patience, a.lr0, a.imgsz, a.batch, a.blur, a.noise) == (60, 15, 0.002, 640, 8, 0.1, 0.1)
    assert a.weights == str(BUNDLED) and BUNDLED.is_file() and a.export is None and a.extra == []
    assert a.export_imgsz is None and build_parser().parse_args(
        ["finetune", "--data", "d.yaml", "--export-imgsz", "320"]).export_imgsz == 320
    with pytest.raises(SystemExit):
        main(["finetune", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    for said in ("60 epochs", "early stopping after 15", "lr0 0.002", "1-epoch warm-up", "no mosaic", "scale 0.25",
                 "hsv_h/s/v 0.015/0.5/0.5", "0.1/0.1 of the images", "always fliplr=0", "(default 640"):
        assert said in help_text, said

    # What finetune hands to train(), without training: the defaults, and a start checkpoint that
    # ultralytics loads as the bundled model.
    seen = {}

    def fake_train(data, model, **kw):
        from ultralytics.nn.tasks import load_checkpoint

        m, _ = load_checkpoint(model)
        seen.update(kw, data=data, state=m.state_dict())
        return SimpleNamespace(best=tmp_path / "no-best.pt", last=tmp_path / "no-last.pt")  # nothing trained

    monkeypatch.setattr(ft, "train", fake_train)
    data = tmp_path / "data.yaml"
    data.write_text("names:\n  0: tapped_area\n  1: trunk\n  2: start_area\n  3: end_area\n")
    ft.finetune(data, epochs=None, device="cpu")
    for k, v in ft.FINETUNE_DEFAULTS.items():
        assert seen[k] == v, k
    assert (seen["epochs"], seen["lr0"], seen["blur"], seen["noise"], seen["device"]) == (60, 0.002, 0.1, 0.1, "cpu")
    bundled, _ = load_weights(BUNDLED)
    assert all(torch.equal(seen["state"][k].half() if bundled[k].is_floating_point() else seen["state"][k],
                           bundled[k]) for k in bundled)


def test_blur_noise_changes_pixels_only():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)
    labels = {"img": img.copy(), "cls": np.array([[1.0]])}
    assert np.array_equal(BlurNoise(0.0, 0.0)(labels)["img"], img)
    for blur, noise in ((1.0, 0.0), (0.0, 1.0)):
        out = BlurNoise(blur, noise)({"img": img.copy(), "cls": labels["cls"]})
        assert out["img"].shape == img.shape and out["img"].dtype == np.uint8
        assert not np.array_equal(out["img"], img) and out["cls"] is labels["cls"]
        assert np.abs(out["img"].astype(int) - img.astype(int)).mean() < 64  # small, not a new image
    with pytest.raises(ValueError, match="probability"):
        BlurNoise(blur=1.5)

    class Compose:  # the part of ultralytics' Compose that add_blur_noise uses
        def __init__(self, ts):
            self.transforms = ts

        def insert(self, i, t):
            self.transforms.insert(i, t)

    c = Compose(["affine", "hsv", "format"])
    add_blur_noise(c, 0.1, 0.2)
    add_blur_noise(c, 0.3, 0.0)  # replaces, never stacks
    assert [type(t).__name__ for t in c.transforms] == ["str", "str", "BlurNoise", "str"]
    assert (c.transforms[2].blur, c.transforms[2].noise) == (0.3, 0.0)
    add_blur_noise(c, 0.0, 0.0)
    assert c.transforms == ["affine", "hsv", "format"]
