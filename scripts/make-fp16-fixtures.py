#!/usr/bin/env python3
"""PyTorch fp16 outputs for some of the engine's parity fixtures (tests/fixtures/nn), the
reference the engine's f16 storage is held to (tests/nn_parity.rs, docs/kernels.md §f16).

For each NAME_HxW given, it loads NAME.safetensors into the ultralytics model, checks that the
f32 forward pass still reproduces NAME_HxW.io.safetensors (so the fp16 file belongs to the same
weights and input), then runs the model and the input in torch.float16 (model.half(), eval mode,
export-mode head) and writes NAME_HxW.fp16.safetensors with output0 and output1 as float16.

    .venv/bin/python scripts/make-fp16-fixtures.py rubber_nc4_192x256 v8nseg_nc4_192x256
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

repo = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(repo / "python"))


def main(argv=None) -> int:
    import torch
    from safetensors.torch import load_file, save_file
    from tapvision_train.reference import forward_export
    from tapvision_train.weights import model_from_weights

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", nargs="+", help="NAME_HxW of an existing NAME_HxW.io.safetensors")
    ap.add_argument("--dir", default=str(repo / "tests/fixtures/nn"))
    args = ap.parse_args(argv)
    d = Path(args.dir)
    for case in args.cases:
        name, _, size = case.rpartition("_")
        io = load_file(str(d / f"{case}.io.safetensors"))
        m, _ = model_from_weights(d / f"{name}.safetensors")
        f32 = forward_export(m, io["images"])
        for k, v in f32.items():
            err = (v.float() - io[k]).abs().max().item()
            scale = io[k].abs().max().item()
            if err > 1e-4 * max(scale, 1.0):
                raise SystemExit(f"{case}: the f32 model no longer reproduces {k} (max |Δ| {err:.3g}); "
                                 "regenerate the io fixture first")
        half = forward_export(m.half(), io["images"].half())
        out = {k: v.contiguous() for k, v in half.items()}
        for k, v in out.items():
            if v.dtype != torch.float16:
                raise SystemExit(f"{case}: {k} came out as {v.dtype}, not float16")
        p = d / f"{case}.fp16.safetensors"
        save_file(out, str(p), metadata={"model": name, "size": size, "torch": torch.__version__,
                                         "what": "export-mode outputs of model.half() on images.half()"})
        errs = {k: f"{(out[k].float() - io[k]).abs().max().item():.3g}" for k in out}
        print(f"{p.name}: fp16 vs fp32 max |Δ| {errs}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
