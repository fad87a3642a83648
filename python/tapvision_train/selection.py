"""``select``: choose among a run's checkpoints by the engine's pose success on held-out frames.

Ultralytics keeps the checkpoint of best validation fitness (mask and box mAP), and mask mAP hardly
sees what a tapping pose depends on: a tapped area whose lower boundary sits one pixel low keeps an
IoU above 0.95 and moves the line by 3-4 mm, past the 2 mm limit (models/README.md, run 10). So the
checkpoint to ship is the one that solves the most frames with the engine itself: each candidate
is exported, ``tapvision pose --weights`` runs it on every selection set (synthetic frames with
truth that no training set shares a seed with), ``tapvision eval`` scores the poses (Eq. 10), and
the candidate with the most successful frames over all sets wins. A tie goes to the candidate
listed first, so a run folder's best.pt (the validation-fitness choice) stands unless the engine
finds a better one.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from .weights import load_weights

REPORT_SCHEMA = "tapvision-select/1"


@dataclass
class Candidate:
    label: str
    path: Path
    weights: Path | None = None  # the engine's weights file (the path itself for a .safetensors)
    same_as: str | None = None  # the label of an earlier candidate with the same tensors
    sets: dict[str, dict] = field(default_factory=dict)  # set name -> {"ta", "ts", "success_percent"}

    @property
    def ts(self) -> int:
        return sum(s["ts"] for s in self.sets.values())

    @property
    def ta(self) -> int:
        return sum(s["ta"] for s in self.sets.values())


def _epoch_number(p: Path) -> int:
    return int(re.fullmatch(r"epoch(\d+)\.pt", p.name).group(1))


def run_candidates(run: Path, most: int) -> list[Path]:
    """A run folder's candidates: weights/best.pt first, then up to ``most - 1`` of the epoch
    checkpoints (``save_period=1``) of the run's second half, evenly spaced and ending with the
    newest; last.pt stands in for them when the run saved none."""
    w = run / "weights"
    if not w.is_dir():
        raise FileNotFoundError(f"{run} is not an ultralytics run folder (no weights/ in it)")
    out = [w / "best.pt"] if (w / "best.pt").is_file() else []
    epochs = sorted((p for p in w.glob("epoch*.pt") if re.fullmatch(r"epoch\d+\.pt", p.name)), key=_epoch_number)
    later = epochs[len(epochs) // 2:]
    k = max(most - len(out), 0)
    if later and k:
        if len(later) > k:  # k evenly spaced, counted back from the newest
            later = [later[len(later) - 1 - int(i * len(later) / k)] for i in reversed(range(k))]
        out += later
    elif (w / "last.pt").is_file() and k:
        out.append(w / "last.pt")
    if not out:
        raise FileNotFoundError(f"{run}/weights holds no checkpoint (best.pt, last.pt or epochN.pt)")
    return out


def expand(items: list[str | Path], most: int) -> list[Candidate]:
    """Checkpoints (.pt), weights files (.safetensors) and run folders, as candidates in order."""
    out: list[Candidate] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            out += [Candidate(f"{p.name}/{c.name}", c) for c in run_candidates(p, most)]
        elif p.is_file() and p.suffix in (".pt", ".safetensors"):
            out.append(Candidate(p.name if p.suffix == ".safetensors" else f"{p.parent.parent.name}/{p.name}", p))
        elif p.exists():
            raise ValueError(f"candidate {p} is neither a .pt checkpoint, a .safetensors weights file nor a run folder")
        else:
            raise FileNotFoundError(f"candidate {p} does not exist")
    labels = [c.label for c in out]
    for i, c in enumerate(out):  # the same name from two folders: tell them apart by their position
        if labels.count(c.label) > 1:
            c.label = f"{i}:{c.label}"
    return out


def tensor_digest(weights: Path) -> str:
    """A digest of the tensors alone (names, dtypes, shapes, values), not of the metadata: best.pt
    and the epoch checkpoint it was copied from export to the same tensors."""
    import torch

    tensors, _ = load_weights(weights)
    h = hashlib.sha256()
    for k in sorted(tensors):
        t = tensors[k].contiguous()
        h.update(f"{k}:{t.dtype}:{tuple(t.shape)};".encode())
        h.update(t.view(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def _engine(cmd: list[str], what: str) -> None:
    """Run the engine; exit status 2 (some frames unsolved) is a result, not an error."""
    try:
        p = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as e:
        raise ValueError(f"cannot run the engine {cmd[0]!r}: {e}") from None
    if p.returncode not in (0, 2):
        last = (p.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise ValueError(f"{what} failed (exit status {p.returncode}): {last}")


def pose_success(engine: str, weights: Path, data: Path, work: Path, conf: float) -> dict:
    """TA, TS and S % of ``weights`` on the synthetic set ``data`` (its frames/ and truth)."""
    poses, metrics = work / "poses", work / "metrics"
    _engine([engine, "pose", "--frames", str(data / "frames"), "--weights", str(weights), "--conf", str(conf),
             "--out", str(poses)], f"tapvision pose on {data}")
    _engine([engine, "eval", "--data", str(data), "--split", "all", "--poses", str(poses), "--out", str(metrics)],
            f"tapvision eval on {data}")
    groups = json.loads((metrics / "metrics.json").read_text())["pose"]["groups"]
    g = next(g for g in groups if g["group"] == "all")
    return {"ta": int(g["ta"]), "ts": int(g["ts"]), "success_percent": float(g["success_percent"])}


def select(items: list[str | Path], sets: list[str | Path], out: str | Path, work: str | Path,
           engine: str | None = None, imgsz: int = 640, most: int = 6, conf: float = 0.25,
           report: str | Path | None = None, log=print) -> dict:
    """Score every candidate on every set, copy the winner's weights file to ``out`` and return the
    report (also written to ``report`` when given). ``work`` must be new or empty."""
    from .export import export

    out, work = Path(out), Path(work)
    if out.exists():
        raise ValueError(f"{out} exists; name a new file (select never overwrites one)")
    if report is not None and Path(report).exists():
        raise ValueError(f"{report} exists; name a new file (select never overwrites one)")
    if work.exists() and any(work.iterdir()):
        raise ValueError(f"work folder {work} is not empty")
    if most < 1:
        raise ValueError("--max must be at least 1")
    data = [Path(s) for s in sets]
    for d in data:
        if not (d / "frames").is_dir():
            raise FileNotFoundError(f"selection set {d} has no frames/ folder (a `tapvision synth` data set)")
    names = [d.name for d in data]
    if len(set(names)) != len(names):
        raise ValueError(f"selection sets must have distinct folder names, got {names}")
    engine = engine or os.environ.get("TAPVISION") or shutil.which("tapvision")
    if not engine:
        raise ValueError("no engine: give --engine, set TAPVISION, or put tapvision on PATH")
    cands = expand(items, most)
    work.mkdir(parents=True, exist_ok=True)
    seen: dict[str, str] = {}
    for i, c in enumerate(cands):
        try:
            if c.path.suffix == ".safetensors":
                c.weights = c.path
            else:
                c.weights = export(c.path, work / f"candidate-{i}.safetensors", imgsz=imgsz)
            digest = tensor_digest(c.weights)
        except Exception as e:  # a damaged or foreign file: say which, in one line
            detail = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ValueError(f"candidate {c.path} cannot be read as weights or a checkpoint: {detail}") from None
        if digest in seen:
            c.same_as = seen[digest]
            log(f"{c.label}: the same weights as {c.same_as}")
            continue
        seen[digest] = c.label
        for d in data:
            c.sets[d.name] = pose_success(engine, c.weights, d, work / f"candidate-{i}" / d.name, conf)
        per_set = ", ".join(f"{k} {v['ts']}/{v['ta']}" for k, v in c.sets.items())
        log(f"{c.label}: {c.ts}/{c.ta} frames solved ({per_set})")
    scored = [c for c in cands if c.same_as is None]
    best = max(scored, key=lambda c: (c.ts, -scored.index(c)))  # ties: the one listed first
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(best.weights, out)
    log(f"chosen: {best.label} ({best.ts}/{best.ta}) -> {out}")
    result = {
        "schema": REPORT_SCHEMA,
        "sets": names,
        "conf": conf,
        "chosen": best.label,
        "candidates": [
            {"label": c.label, "checkpoint": c.path.name, "same_as": c.same_as, "ts": None if c.same_as else c.ts,
             "ta": None if c.same_as else c.ta, "sets": c.sets or None}
            for c in cands
        ],
    }
    if report is not None:
        Path(report).write_text(json.dumps(result, indent=1) + "\n")
    return result
