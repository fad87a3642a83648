"""tapvision_train select: the candidate that solves the most frames wins, ties go to the first listed,
identical weights are scored once, and a run folder stands for best.pt plus its later epochs. The
engine here is a stand-in that scores each weights file by a table in its metadata, so the choice
is checked against known answers; tests/test_gpu_train.py takes the real engine through it."""

from __future__ import annotations

import json
import stat
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import save_file

from tapvision_train.cli import main
from tapvision_train.selection import run_candidates, select

# `pose` records which weights it ran; `eval` reads their "fake_ts" table ({set name: frames solved
# of 5}); a weights file with "fake_fail" makes pose fail as the engine does, status 1 and one line.
FAKE_ENGINE = f"""#!{sys.executable}
import json, struct, sys
from pathlib import Path
cmd, args = sys.argv[1], sys.argv[2:]
opt = {{args[i]: args[i + 1] for i in range(0, len(args) - 1) if args[i].startswith("--")}}
out = Path(opt["--out"])
out.mkdir(parents=True)
if cmd == "pose":
    raw = open(opt["--weights"], "rb").read()
    meta = json.loads(raw[8:8 + struct.unpack("<Q", raw[:8])[0]])["__metadata__"]
    if "fake_fail" in meta:
        print("error: " + meta["fake_fail"], file=sys.stderr)
        sys.exit(1)
    (out / "ran.json").write_text(json.dumps({{"weights": opt["--weights"], "meta": meta}}))
    sys.exit(2)  # some frames unsolved: a result, not an error
assert cmd == "eval", cmd
ran = json.loads((Path(opt["--poses"]) / "ran.json").read_text())
ts = json.loads(ran["meta"]["fake_ts"])[Path(opt["--data"]).name]
groups = [{{"group": "all", "ta": 5, "ts": ts, "success_percent": 20.0 * ts}}]
(out / "metrics.json").write_text(json.dumps({{"pose": {{"groups": groups, "samples": []}}}}))
"""


@pytest.fixture
def engine(tmp_path) -> str:
    p = tmp_path / "fake-tapvision"
    p.write_text(FAKE_ENGINE)
    p.chmod(p.stat().st_mode | stat.S_IXUSR)
    return str(p)


@pytest.fixture
def sets(tmp_path) -> list[Path]:
    out = []
    for name in ("held", "classic"):
        d = tmp_path / "sets" / name
        (d / "frames").mkdir(parents=True)
        out.append(d)
    return out


def weights(path: Path, value: float, **meta) -> Path:
    t = {"a.weight": torch.full((3, 2), value, dtype=torch.float16), "a.num_batches_tracked": torch.tensor(7)}
    save_file(t, str(path), metadata={k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()})
    return path


def test_the_most_frames_solved_over_all_sets_wins(tmp_path, engine, sets):
    a = weights(tmp_path / "a.safetensors", 1.0, fake_ts={"held": 4, "classic": 1})  # 5 in all
    b = weights(tmp_path / "b.safetensors", 2.0, fake_ts={"held": 2, "classic": 5})  # 7: the most
    c = weights(tmp_path / "c.safetensors", 3.0, fake_ts={"held": 5, "classic": 0})  # best on one set only
    out, report = tmp_path / "chosen.safetensors", tmp_path / "report.json"
    r = select([a, b, c], sets, out, tmp_path / "work", engine=engine, report=report, log=lambda *_: None)
    assert r["chosen"] == "b.safetensors"
    assert out.read_bytes() == b.read_bytes()
    assert [(x["label"], x["ts"], x["ta"]) for x in r["candidates"]] == [
        ("a.safetensors", 5, 10), ("b.safetensors", 7, 10), ("c.safetensors", 5, 10)]
    assert r["candidates"][1]["sets"] == {"held": {"ta": 5, "ts": 2, "success_percent": 40.0},
                                          "classic": {"ta": 5, "ts": 5, "success_percent": 100.0}}
    assert json.loads(report.read_text()) == r


def test_a_tie_goes_to_the_first_and_identical_weights_are_scored_once(tmp_path, engine, sets):
    first = weights(tmp_path / "first.safetensors", 1.0, fake_ts={"held": 3, "classic": 3})
    # The same tensors under other metadata (best.pt and its epoch file): not scored again, so its
    # table, which would win, is never read.
    twin = weights(tmp_path / "twin.safetensors", 1.0, fake_ts={"held": 5, "classic": 5})
    tied = weights(tmp_path / "tied.safetensors", 2.0, fake_ts={"held": 5, "classic": 1})
    out = tmp_path / "chosen.safetensors"
    r = select([first, twin, tied], sets, out, tmp_path / "work", engine=engine, log=lambda *_: None)
    assert r["chosen"] == "first.safetensors"
    assert r["candidates"][1] == {"label": "twin.safetensors", "checkpoint": "twin.safetensors",
                                  "same_as": "first.safetensors", "ts": None, "ta": None, "sets": None}
    assert out.read_bytes() == first.read_bytes()


def test_a_run_folder_stands_for_best_and_its_later_epochs(tmp_path):
    w = tmp_path / "run" / "weights"
    w.mkdir(parents=True)
    for n in ["best.pt", "last.pt"] + [f"epoch{i}.pt" for i in range(10)]:
        (w / n).write_bytes(b"")
    assert [p.name for p in run_candidates(tmp_path / "run", 4)] == ["best.pt", "epoch6.pt", "epoch8.pt", "epoch9.pt"]
    assert [p.name for p in run_candidates(tmp_path / "run", 9)] == ["best.pt"] + [f"epoch{i}.pt" for i in range(5, 10)]
    assert [p.name for p in run_candidates(tmp_path / "run", 1)] == ["best.pt"]
    for i in range(10):
        (w / f"epoch{i}.pt").unlink()
    assert [p.name for p in run_candidates(tmp_path / "run", 4)] == ["best.pt", "last.pt"]  # no epoch files


def test_bad_input_is_one_line_and_nothing_is_overwritten(tmp_path, engine, sets, capsys):
    a = weights(tmp_path / "a.safetensors", 1.0, fake_ts={"held": 1, "classic": 1})
    broken = weights(tmp_path / "broken.safetensors", 2.0, fake_fail="no Vulkan adapter")
    mine = tmp_path / "mine.safetensors"
    mine.write_text("keep")
    new = str(tmp_path / "new.safetensors")

    def run(*cands: Path, out: str = new, work: str, data=sets) -> tuple[int, str]:
        rc = main(["select", *map(str, cands), "--sets", *map(str, data), "--engine", engine, "--out", out,
                   "--work", str(tmp_path / work)])
        return rc, capsys.readouterr().err.strip()

    def fails(*cands: Path, **kw) -> str:
        rc, err = run(*cands, **kw)
        assert rc == 1 and len(err.splitlines()) == 1 and err.startswith("error: "), err
        return err

    assert "exists" in fails(a, out=str(mine), work="w0")
    assert mine.read_text() == "keep"
    assert "no frames/ folder" in fails(a, work="w1", data=[tmp_path])
    err = fails(a, broken, work="w2")
    assert "exit status 1" in err and "no Vulkan adapter" in err
    assert "does not exist" in fails(tmp_path / "none.pt", work="w3")
    damaged = tmp_path / "damaged.pt"
    damaged.write_bytes(b"not a checkpoint")
    assert "damaged.pt cannot be read as weights or a checkpoint" in fails(a, damaged, work="w5")
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(a.read_bytes()[:40])
    assert "cut.safetensors cannot be read" in fails(cut, work="w6")
    assert not Path(new).exists()
    assert run(a, work="w4") == (0, "")
    assert Path(new).read_bytes() == a.read_bytes()
