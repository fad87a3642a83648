"""Fine-tune a tapvision weights file (by default the bundled ``models/yolov8n-rubber.safetensors``)
on a few hundred of your own labelled frames, and export the result for the engine.

    python -m tapvision_train finetune --data DATASET/data.yaml --export my.safetensors

The weights file is rebuilt as an ultralytics model (``weights.model_from_weights``) and handed to
``train.train`` as a checkpoint in a temporary folder, so the run has everything ``train`` has: the
NWD box loss, one pixel-coverage mask per instance, the proto-stride-aware validator.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import torch

from .train import PAPER_DEFAULTS, best_checkpoint, train
from .weights import model_from_weights

BUNDLED = Path(__file__).resolve().parents[2] / "models" / "yolov8n-rubber.safetensors"

# Defaults for a few hundred real frames starting from a trained model. Each differs from
# training from scratch (train.PAPER_DEFAULTS) for the reason next to it.
FINETUNE_DEFAULTS: dict[str, Any] = {
    # A trained start converges in tens of epochs, and a few hundred frames overfit long before
    # 300: stop when the validation fitness has not improved for 15 epochs.
    "epochs": 60,
    "patience": 15,
    # A fifth of the from-scratch rate: big steps would first undo what the model already knows.
    "lr0": PAPER_DEFAULTS["lr0"] / 5,
    # A short warm-up, with the biases ramping up from 0 like the weights (ultralytics starts them
    # at 0.1, 50x lr0 here, which would shake the trained head).
    "warmup_epochs": 1.0,
    "warmup_bias_lr": 0.0,
    # The start area is the right end of the cut and the end area the left: a mirrored frame
    # swaps their meaning. Forced; finetune refuses fliplr > 0.
    "fliplr": 0.0,
    # No mosaic (tiles shorter than the trunk teach trunk fragments, models/README.md) and mild
    # scale jitter, as the bundled model's last runs.
    "mosaic": 0.0,
    "close_mosaic": 0,
    "scale": 0.25,
    # Colour for a new camera and new light: a small hue shift (bark and latex colour are cues),
    # stronger saturation and brightness changes (white balance, exposure, sun against shade).
    "hsv_h": 0.015,
    "hsv_s": 0.5,
    "hsv_v": 0.5,
}
# Probabilities of augment.BlurNoise per training image: some soft focus and sensor noise.
FINETUNE_BLUR = 0.1
FINETUNE_NOISE = 0.1


class FinetuneError(ValueError):
    """A fine-tuning request that cannot work (printed as one line by the command)."""


def _data_names(data: str | Path) -> list[str]:
    import yaml

    path = Path(data)
    if not path.is_file():
        raise FileNotFoundError(f"data set {path} does not exist")
    d = yaml.safe_load(path.read_text()) or {}
    names = d.get("names")
    if isinstance(names, dict):
        return [str(names[k]) for k in sorted(names)]
    if isinstance(names, list):
        return [str(n) for n in names]
    raise FinetuneError(f"{path} has no `names` list")


def finetune(
    data: str | Path,
    weights: str | Path = BUNDLED,
    export: str | Path | None = None,
    dtype: str = "f16",
    export_imgsz: int | None = None,
    blur: float = FINETUNE_BLUR,
    noise: float = FINETUNE_NOISE,
    **overrides: Any,
):
    """Fine-tune ``weights`` on ``data``; returns (trainer, exported path or None). ``overrides`` are
    ultralytics training arguments over FINETUNE_DEFAULTS (``None`` values are ignored) and the
    keywords of ``train.train`` (``nwd_ratio``, ``coverage_masks``, ...). ``export_imgsz`` is the
    input size written into the exported file, by default the start weights': the size the engine
    runs whole frames at. The training size says nothing about it: native-scale crops train at
    ``imgsz`` 384 a model that runs 640x360 frames at 640."""
    overrides = {k: v for k, v in overrides.items() if v is not None}
    fliplr = overrides.get("fliplr", 0.0)
    if fliplr:
        raise FinetuneError(f"fliplr={fliplr} refused: a mirrored frame swaps the start and end areas; "
                            "finetune always trains with fliplr=0")
    weights = Path(weights)
    if not weights.is_file():
        raise FileNotFoundError(f"weights {weights} do not exist")
    model, meta = model_from_weights(weights)
    start_imgsz = int(meta.get("imgsz", 640))
    names = [model.names[k] for k in sorted(model.names)]
    data_names = _data_names(data)
    if data_names != names:
        raise FinetuneError(f"{data} names the classes {data_names}, {weights.name} was trained on {names} "
                            "(same names, same order: the engine reads the class ids)")
    args = {**FINETUNE_DEFAULTS, **overrides}
    with tempfile.TemporaryDirectory(prefix="tapvision-finetune-") as tmp:
        # ultralytics starts from a checkpoint file: the model as a .pt, as its own checkpoints hold it.
        start = Path(tmp) / f"{weights.stem}.pt"
        torch.save({"model": model.half(), "train_args": {"imgsz": start_imgsz}}, start)
        trainer = train(data=str(data), model=str(start), blur=blur, noise=noise, **args)
    run_imgsz = export_imgsz if export_imgsz is not None else start_imgsz
    from .export import export as export_pt, stamp_run

    stamp_run(trainer, run_imgsz)
    out = None
    if export:
        out = export_pt(best_checkpoint(trainer), export, dtype=dtype, imgsz=run_imgsz)
    return trainer, out
