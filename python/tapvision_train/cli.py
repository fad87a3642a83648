"""tapvision's training companion: train YOLOv8n-rubber (or any ultralytics segmentation YAML) with
the NWD box loss, export checkpoints to the engine's weights file, and make reference fixtures.

    python -m tapvision_train {reference,train,finetune,export,select,crops,labelme} --help
"""

from __future__ import annotations

import argparse
import sys


def _reference(a: argparse.Namespace) -> int:
    from .reference import make_reference, parse_sizes, reference_for_weights

    if a.weights:
        reference_for_weights(a.weights, a.out, parse_sizes(a.sizes), name=a.name, seed=a.seed)
        return 0
    if not a.model or not a.name:
        raise ValueError("reference needs --model and --name (or --weights)")
    make_reference(
        model=a.model,
        out_dir=a.out,
        name=a.name,
        sizes=parse_sizes(a.sizes),
        nc=a.nc,
        depth=a.depth,
        width=a.width,
        dtype=a.dtype,
        seed=a.seed,
        imgsz=a.imgsz,
        weights_only=a.weights_only,
    )
    return 0


def _parse_value(v: str):
    """ultralytics-style value: int, float, bool, None or string."""
    low = v.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    for t in (int, float):
        try:
            return t(v)
        except ValueError:
            pass
    return v


def _extra(items: list[str]) -> dict:
    extra = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep:
            raise ValueError(f"extra training argument {item!r} is not key=value")
        extra[k.strip()] = _parse_value(v)
    return extra


def _train(a: argparse.Namespace) -> int:
    from .train import best_checkpoint, train

    extra = _extra(a.extra)
    overrides = dict(
        imgsz=a.imgsz, epochs=a.epochs, batch=a.batch, workers=a.workers, device=a.device,
        project=a.project, name=a.name, patience=a.patience, time=a.time, seed=a.seed,
        optimizer=a.optimizer, lr0=a.lr0, momentum=a.momentum, weight_decay=a.weight_decay,
        pretrained=a.pretrained, exist_ok=a.exist_ok or None, plots=(False if a.no_plots else None),
    )
    overrides.update(extra)
    t = train(data=a.data, model=a.model, nwd_ratio=a.nwd_ratio, nwd_constant=a.nwd_constant,
              nwd_pixels=not a.nwd_grid_units, coverage_masks=not a.stock_masks,
              label_convention=a.label_convention, **overrides)
    print(f"best checkpoint: {best_checkpoint(t)}")
    if a.export_imgsz is not None:
        from .export import stamp_run

        stamp_run(t, a.export_imgsz)
    if a.export:
        from .export import export

        print(f"exported: {export(best_checkpoint(t), a.export, dtype=a.dtype, imgsz=a.export_imgsz)}")
    return 0


def _finetune(a: argparse.Namespace) -> int:
    from .finetune import finetune
    from .train import best_checkpoint

    overrides = dict(
        imgsz=a.imgsz, epochs=a.epochs, patience=a.patience, batch=a.batch, lr0=a.lr0, workers=a.workers,
        device=a.device, project=a.project, name=a.name, exist_ok=a.exist_ok or None, seed=a.seed,
        plots=(False if a.no_plots else None),
    )
    overrides.update(_extra(a.extra))
    t, out = finetune(a.data, weights=a.weights, export=a.export, dtype=a.dtype, export_imgsz=a.export_imgsz,
                      blur=a.blur, noise=a.noise, **overrides)
    print(f"best checkpoint: {best_checkpoint(t)}")
    if out:
        print(f"exported: {out}")
    return 0


def _export(a: argparse.Namespace) -> int:
    from .export import export

    print(export(a.checkpoint, a.output, dtype=a.dtype, imgsz=a.imgsz))
    return 0


def _select(a: argparse.Namespace) -> int:
    from .selection import select

    select(a.candidates, a.sets, a.out, work=a.work, engine=a.engine, imgsz=a.imgsz, most=a.max, conf=a.conf,
           report=a.report)
    return 0


def _labelme(a: argparse.Namespace) -> int:
    from .labelme import convert

    r = convert(a.src, a.out, val=a.val, seed=a.seed, overwrite=a.overwrite)
    kept = ", ".join(f"{n} {k}" for n, k in r.instances.items())
    print(f"{r.images['train']} train + {r.images['val']} val images ({kept}); {len(r.skipped)} shapes or files "
          f"skipped, {r.clipped_points} points clipped to the image: see {a.out}/report.json -> {a.out}/data.yaml")
    return 0


def _crops(a: argparse.Namespace) -> int:
    from .crops import make_crops

    counts = make_crops(a.data, a.out, size=a.size, per_image=a.per_image, keep_class=a.keep_class,
                        min_area_px=a.min_area, seed=a.seed)
    print(", ".join(f"{k}: {v} crops" for k, v in counts.items()) + f" -> {a.out}/data.yaml")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m tapvision_train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser(
        "reference",
        help="random-weight model + inputs + ultralytics outputs (engine parity fixtures)",
        description="Build a model from a YAML with random weights and randomised BatchNorm statistics; "
        "write NAME.safetensors (docs/design.md §3.3) and NAME_HxW.io.safetensors (images, output0, output1) per size.",
    )
    r.add_argument("--model", default=None, help="model YAML, e.g. models/yolov8n-seg.yaml")
    r.add_argument("--weights", default=None,
                   help="instead of --model: an existing weights file (e.g. an exported trained model); "
                   "only the NAME_HxW.io.safetensors files are written")
    r.add_argument("--out", required=True, help="output folder, e.g. tests/fixtures/nn")
    r.add_argument("--name", default=None, help="file stem, e.g. v8nseg_nc4 (default with --weights: its stem)")
    r.add_argument("--sizes", default="192x256", help="comma-separated HxW input sizes (default 192x256)")
    r.add_argument("--nc", type=int, default=None, help="number of classes (default: the YAML's)")
    r.add_argument("--depth", type=float, default=None, help="override the scale's depth multiplier")
    r.add_argument("--width", type=float, default=None, help="override the scale's width multiplier")
    r.add_argument("--dtype", choices=["f16", "f32"], default="f16", help="weights dtype (default f16)")
    r.add_argument("--seed", type=int, default=0, help="random seed for weights and inputs (default 0)")
    r.add_argument("--imgsz", type=int, default=640, help="imgsz written to the metadata (default 640)")
    r.add_argument("--weights-only", action="store_true", help="write only the weights file")
    r.set_defaults(func=_reference)

    from .train import PAPER_DEFAULTS as P

    t = sub.add_parser(
        "train",
        help="train with ultralytics + the rubber modules + NWD loss (paper defaults)",
        description="Train a segmentation model. Defaults are the paper's (SGD, lr0 0.01, momentum 0.937, "
        "weight decay 5e-4, batch 8, 300 epochs, NWD box loss). Any other ultralytics training argument "
        "can be given as key=value after the options.",
    )
    t.add_argument("--data", required=True, help="ultralytics data YAML (YOLO-seg labels)")
    t.add_argument("--model", default="models/yolov8n-rubber.yaml", help="model YAML or .pt (default %(default)s)")
    t.add_argument("--imgsz", type=int, default=P["imgsz"], help="training image size (default %(default)s)")
    t.add_argument("--epochs", type=int, default=P["epochs"], help="epochs (default %(default)s)")
    t.add_argument("--batch", type=int, default=P["batch"], help="batch size (default %(default)s)")
    t.add_argument("--workers", type=int, default=None, help="data loader workers (ultralytics default 8)")
    t.add_argument("--device", default=None, help="device: cpu, 0, 0,1 ... (ultralytics default: auto)")
    t.add_argument("--project", default=None, help="output project folder (ultralytics default runs/segment)")
    t.add_argument("--name", default=None, help="run name (ultralytics default train)")
    t.add_argument("--exist-ok", action="store_true", help="reuse an existing project/name folder")
    t.add_argument("--patience", type=int, default=None, help="early-stopping patience in epochs (default 100)")
    t.add_argument("--time", type=float, default=None, help="time limit in hours (overrides epochs)")
    t.add_argument("--seed", type=int, default=None, help="random seed (ultralytics default 0)")
    t.add_argument("--pretrained", default=None, help="checkpoint (.pt) whose matching weights initialise the model")
    t.add_argument("--optimizer", default=P["optimizer"], help="optimizer (default %(default)s)")
    t.add_argument("--lr0", type=float, default=P["lr0"], help="initial learning rate (default %(default)s)")
    t.add_argument("--momentum", type=float, default=P["momentum"], help="SGD momentum (default %(default)s)")
    t.add_argument("--weight-decay", type=float, default=P["weight_decay"], help="weight decay (default %(default)s)")
    t.add_argument("--nwd-ratio", type=float, default=1.0,
                   help="box loss = (1-r)*CIoU + r*NWD; 1 = paper (NWD only), 0 = stock CIoU (default %(default)s)")
    t.add_argument("--nwd-constant", type=float, default=12.8, help="NWD normalising constant C (default %(default)s)")
    t.add_argument("--stock-masks", action="store_true",
                   help="train on ultralytics' own polygon masks (about 0.7 px larger than the polygon on every "
                        "side) instead of pixel-coverage masks")
    t.add_argument("--label-convention", choices=["pixels", "edges"], default="pixels",
                   help="label polygons through boundary pixels' centres (tapvision synth, ultralytics) or over "
                        "pixel edges (COCO), as tapvision pose --label-convention (default %(default)s)")
    t.add_argument("--nwd-grid-units", action="store_true",
                   help="apply C to boxes in grid (stride) units as many forks do, instead of pixels")
    t.add_argument("--no-plots", action="store_true", help="do not draw plots (no font download needed)")
    t.add_argument("--export", default=None, metavar="OUT.safetensors", help="export the best checkpoint when done")
    t.add_argument("--dtype", choices=["f16", "f32"], default="f16", help="dtype for --export (default f16)")
    t.add_argument("--export-imgsz", type=int, default=None, metavar="N",
                   help="the size the engine runs whole frames at, recorded in the run's best.pt and last.pt and "
                   "written into --export (default: the training --imgsz; give 640 when training on `crops`)")
    t.add_argument("extra", nargs="*", metavar="key=value", help="further ultralytics training arguments")
    t.set_defaults(func=_train)

    from .finetune import BUNDLED, FINETUNE_BLUR, FINETUNE_DEFAULTS as F, FINETUNE_NOISE

    f = sub.add_parser(
        "finetune",
        help="fine-tune the bundled model (or any weights file) on your own labelled frames",
        description="Start from a tapvision weights file and train on a data set of a few hundred frames "
        "(e.g. `labelme`'s output), with the train command's NWD loss and masks and defaults for the job: "
        f"{F['epochs']} epochs with early stopping after {F['patience']} without improvement, lr0 {F['lr0']:g} "
        f"(a fifth of training from scratch), a {F['warmup_epochs']:g}-epoch warm-up, no mosaic, scale "
        f"{F['scale']:g}, hsv_h/s/v {F['hsv_h']:g}/{F['hsv_s']:g}/{F['hsv_v']:g}, blur and noise on "
        f"{FINETUNE_BLUR:g}/{FINETUNE_NOISE:g} of the images, and always fliplr=0 (a mirrored frame swaps "
        "the start and end areas; fliplr>0 is refused). The data set must name the weights' classes in "
        "their order. Any other ultralytics training argument can be given as key=value.",
    )
    f.add_argument("--data", required=True, help="ultralytics data YAML, e.g. DATASET/data.yaml from `labelme`")
    f.add_argument("--weights", default=str(BUNDLED), metavar="W.safetensors",
                   help="tapvision weights file to start from (default: the bundled models/yolov8n-rubber.safetensors)")
    f.add_argument("--imgsz", type=int, default=P["imgsz"],
                   help="training image size (default %(default)s, the size the engine runs at)")
    f.add_argument("--epochs", type=int, default=F["epochs"], help="at most this many epochs (default %(default)s)")
    f.add_argument("--patience", type=int, default=F["patience"],
                   help="stop after this many epochs without a better validation fitness (default %(default)s)")
    f.add_argument("--batch", type=int, default=P["batch"], help="batch size (default %(default)s)")
    f.add_argument("--lr0", type=float, default=F["lr0"],
                   help="initial learning rate (default %(default)s: a fifth of train's 0.01)")
    f.add_argument("--blur", type=float, default=FINETUNE_BLUR,
                   help="share of training images blurred (3 or 5 px Gaussian; default %(default)s)")
    f.add_argument("--noise", type=float, default=FINETUNE_NOISE,
                   help="share of training images given sensor noise (sigma 1-8 grey levels; default %(default)s)")
    f.add_argument("--workers", type=int, default=None, help="data loader workers (ultralytics default 8)")
    f.add_argument("--device", default=None, help="device: cpu, 0, ... (ultralytics default: auto)")
    f.add_argument("--project", default=None, help="output project folder (ultralytics default runs/segment)")
    f.add_argument("--name", default=None, help="run name (ultralytics default train)")
    f.add_argument("--exist-ok", action="store_true", help="reuse an existing project/name folder")
    f.add_argument("--seed", type=int, default=None, help="random seed (ultralytics default 0)")
    f.add_argument("--no-plots", action="store_true", help="do not draw plots (no font download needed)")
    f.add_argument("--export", default=None, metavar="OUT.safetensors",
                   help="write the best checkpoint as a tapvision weights file (for eval/pose --weights)")
    f.add_argument("--dtype", choices=["f16", "f32"], default="f16", help="dtype for --export (default f16)")
    f.add_argument("--export-imgsz", type=int, default=None, metavar="N",
                   help="input size written into the --export file (default: the start weights', 640 for the "
                   "bundled model: the size the engine runs whole frames at, whatever --imgsz training used)")
    f.add_argument("extra", nargs="*", metavar="key=value", help="further ultralytics training arguments")
    f.set_defaults(func=_finetune)

    e = sub.add_parser(
        "export",
        help="ultralytics .pt checkpoint -> engine weights file (docs/design.md §3.3)",
        description="Write the unfused state_dict of an ultralytics checkpoint as safetensors with metadata "
        "yaml (model.yaml as JSON), names (JSON list) and imgsz.",
    )
    e.add_argument("checkpoint", help="ultralytics checkpoint, e.g. runs/segment/train/weights/best.pt")
    e.add_argument("output", help="output .safetensors file")
    e.add_argument("--dtype", choices=["f16", "f32"], default="f16", help="tensor dtype (default f16)")
    e.add_argument("--imgsz", type=int, default=None,
                   help="imgsz metadata (default: the size finetune recorded in the checkpoint, else its "
                   "training size)")
    e.set_defaults(func=_export)

    s = sub.add_parser(
        "select",
        help="choose among checkpoints by the engine's pose success on held-out synthetic frames",
        description="Export every candidate, run `tapvision pose --weights` on each selection set (a "
        "`tapvision synth` data set no training set shares a seed with), score it with `tapvision eval` and "
        "copy the weights of the candidate that solves the most frames over all sets to OUT; a tie goes to "
        "the candidate listed first. Validation mask mAP, which picks ultralytics' best.pt, hardly sees the "
        "one-pixel boundary shifts that decide a pose. A run folder stands for its best.pt and up to --max - 1 "
        "epoch checkpoints of its second half (train with save_period=1 to keep them).",
    )
    s.add_argument("candidates", nargs="+", metavar="CANDIDATE",
                   help="a checkpoint (.pt), a weights file (.safetensors) or a run folder (runs/segment/NAME)")
    s.add_argument("--sets", nargs="+", required=True, metavar="DATA", help="selection sets (tapvision synth folders)")
    s.add_argument("--out", required=True, metavar="OUT.safetensors", help="the chosen weights (a new file)")
    s.add_argument("--work", required=True, help="a new or empty folder for the exports, poses and metrics")
    s.add_argument("--report", default=None, metavar="FILE.json", help="every candidate's score per set (a new file)")
    s.add_argument("--engine", default=None, help="the tapvision binary (default: $TAPVISION, else tapvision on PATH)")
    s.add_argument("--imgsz", type=int, default=640,
                   help="size the engine runs whole frames at, written into each export (default %(default)s)")
    s.add_argument("--max", type=int, default=6, help="candidates per run folder (default %(default)s)")
    s.add_argument("--conf", type=float, default=0.25, help="pose detection threshold (default %(default)s, as pose)")
    s.set_defaults(func=_select)

    c = sub.add_parser(
        "crops",
        help="native-scale square crops of a data set (train small objects at a small imgsz)",
        description="Crop every image of a YOLO-seg data set to SIZE x SIZE around the target trunk, at the "
        "image's own scale, clipping the polygons. Training the crops at --imgsz SIZE keeps objects as "
        "big as they are when the engine runs the whole frame at its full size.",
    )
    c.add_argument("--data", required=True, help="source data.yaml")
    c.add_argument("--out", required=True, help="output folder (gets images/, labels/ and data.yaml)")
    c.add_argument("--size", type=int, default=320, help="crop side in pixels (default %(default)s)")
    c.add_argument("--per-image", type=int, default=1, help="crops per source image (default %(default)s)")
    c.add_argument("--keep-class", type=int, default=1, help="class the crop must hold (default 1, trunk)")
    c.add_argument("--min-area", type=float, default=4.0, help="drop clipped polygons below this many px²")
    c.add_argument("--seed", type=int, default=0, help="random seed for the crop offsets (default 0)")
    c.set_defaults(func=_crops)

    m = sub.add_parser(
        "labelme",
        help="Labelme annotations (polygons of the four classes) to a YOLO-seg + COCO data set",
        description="Converts a folder of Labelme JSON files into the data set layout of `tapvision synth` "
        "(images/, labels/ YOLO-seg, annotations/ COCO, data.yaml) with a seeded train/val split, and "
        "writes report.json listing every shape skipped and why.",
    )
    m.add_argument("--in", dest="src", required=True, help="folder of Labelme *.json files (images beside them)")
    m.add_argument("--out", required=True, help="data set folder to write (must be new or empty)")
    m.add_argument("--val", type=float, default=0.2, help="share of the files for validation (default %(default)s)")
    m.add_argument("--seed", type=int, default=0, help="seed of the split (default %(default)s)")
    m.add_argument("--overwrite", action="store_true", help="replace the data set already in --out")
    m.set_defaults(func=_labelme)
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    try:
        return a.func(a)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
