"""``export BEST.pt OUT.safetensors``: an ultralytics checkpoint -> the engine's weights file
(design.md §3.3: unfused state_dict, f16 or f32, metadata yaml/names/imgsz)."""

from __future__ import annotations

from pathlib import Path

from .weights import save_weights


def load_pt(path: str | Path):
    """(model in f32 eval mode, checkpoint dict) of an ultralytics .pt checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    from ultralytics.nn.tasks import load_checkpoint

    model, ckpt = load_checkpoint(str(path))
    return model.float().eval(), ckpt


def class_names(model) -> list[str]:
    names = getattr(model, "names", None) or {}
    if isinstance(names, dict):
        return [str(names[k]) for k in sorted(names)]
    return [str(n) for n in names]


# The checkpoint key under which the companion records the size the engine runs the model's
# frames at (ultralytics ignores keys it does not know).
RUN_IMGSZ_KEY = "tapvision_run_imgsz"


def stamp_run_imgsz(pt: str | Path, imgsz: int) -> None:
    """Record in checkpoint ``pt`` the input size the engine will run it at: a model trained on
    native-scale crops (``imgsz`` 384) runs whole 640x360 frames at 640."""
    import torch

    ckpt = torch.load(str(pt), map_location="cpu", weights_only=False)
    ckpt[RUN_IMGSZ_KEY] = int(imgsz)
    tmp = Path(str(pt) + ".tmp")
    torch.save(ckpt, tmp)
    tmp.replace(pt)


def stamp_run(trainer, imgsz: int) -> None:
    """Stamp ``imgsz`` into a finished run's best.pt and last.pt, so that a later ``export`` of
    either without --imgsz writes the size the engine runs frames at, not the training size."""
    for pt in (trainer.best, trainer.last):
        if Path(pt).is_file():
            stamp_run_imgsz(pt, imgsz)


def run_imgsz(ckpt: dict) -> int:
    """The size to write into the weights' metadata: the one recorded by ``stamp_run_imgsz``
    (finetune does, and train with --export-imgsz), else the checkpoint's training size, else 640."""
    if ckpt.get(RUN_IMGSZ_KEY):
        return int(ckpt[RUN_IMGSZ_KEY])
    sz = (ckpt.get("train_args") or {}).get("imgsz", 640)
    return int(max(sz) if isinstance(sz, (list, tuple)) else sz)


def export(pt: str | Path, out: str | Path, dtype: str = "f16", imgsz: int | None = None) -> Path:
    """Write ``out`` from checkpoint ``pt``. ``imgsz`` defaults to ``run_imgsz`` of the checkpoint."""
    model, ckpt = load_pt(pt)
    if imgsz is None:
        imgsz = run_imgsz(ckpt)
    names = class_names(model)
    nc = int(model.yaml.get("nc", len(names)))
    if len(names) != nc:
        names = [names[i] if i < len(names) else str(i) for i in range(nc)]
    return save_weights(model, out, names=names, imgsz=imgsz, dtype=dtype)
