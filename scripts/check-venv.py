"""Compares a Python environment with python/constraints.txt (run with that environment's python).

Prints one line per difference, "NAME installed-version (pinned pinned-version)" or
"NAME missing (pinned ...)", and exits 1 if there is any; exits 0 when the environment matches.
Checked: every pinned package that is installed, and every package the tests need (torch, the
companion `tapvision-train` from this checkout, and its requirements with the `test` extra).
Standard library only, so it runs in a bare venv.

    check-venv.py --to-install REPORT

prints instead, one `NAME==VERSION` a line (torch first), what scripts/setup.sh installs one at a
time without requirements: each package of REPORT (pip's `--dry-run --report` of the companion
with its test extra at the pins) and each pinned package installed at another version, wherever
the environment does not have that version. The companion itself and triton (a torch requirement
only torch.compile on CUDA uses, 1 GB) are left out of REPORT's packages.
"""

from __future__ import annotations

import json
import re
import sys
from importlib import metadata
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_pins(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        if not sep:
            sys.exit(f"check-venv: {path.name}: '{line}' is not NAME==VERSION")
        pins[canonical(name)] = version.strip()
    return pins


def requirement_name(requirement: str) -> str | None:
    """The distribution a requirement string names, if it applies without extras ('extra ==' markers
    are included only for the test extra)."""
    spec, _, marker = requirement.partition(";")
    if "extra" in marker and '"test"' not in marker and "'test'" not in marker:
        return None
    match = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", spec)
    return canonical(match.group(1)) if match else None


def companion_problem() -> str | None:
    """Whether `tapvision-train` is installed, and editable from this checkout's python/."""
    try:
        dist = metadata.distribution("tapvision-train")
    except metadata.PackageNotFoundError:
        return "tapvision-train missing (the companion, pip install -e ./python[test])"
    try:
        import tapvision_train
    except ImportError as e:
        return f"tapvision-train does not import ({e})"
    where = Path(tapvision_train.__file__).resolve().parent
    if where != REPO / "python" / "tapvision_train":
        return f"tapvision-train {dist.version} is installed from another checkout ({where.parent.name})"
    return None


def installed_versions() -> dict[str, str]:
    return {canonical(d.metadata["Name"]): d.version for d in metadata.distributions() if d.metadata["Name"]}


def to_install(report: Path, pins: dict[str, str]) -> list[str]:
    installed = installed_versions()
    wanted = {canonical(item["metadata"]["name"]): item["metadata"]["version"]
              for item in json.loads(report.read_text())["install"]}
    wanted.pop("tapvision-train", None)
    wanted.pop("triton", None)
    wanted.update({n: pins[n] for n in set(pins) & set(installed)})
    return [f"{n}=={wanted[n]}" for n in sorted(wanted, key=lambda n: (n != "torch", n)) if installed.get(n) != wanted[n]]


def main() -> int:
    pins = read_pins(REPO / "python" / "constraints.txt")
    if sys.argv[1:2] == ["--to-install"] and len(sys.argv) == 3:
        for line in to_install(Path(sys.argv[2]), pins):
            print(line)
        return 0
    installed = installed_versions()
    needed = {"torch", "tapvision-train"}
    try:
        needed |= {n for r in metadata.requires("tapvision-train") or [] if (n := requirement_name(r))}
    except metadata.PackageNotFoundError:
        pass
    problems = []
    for name in sorted(set(pins) & set(installed) | needed - {"tapvision-train"}):
        have, want = installed.get(name), pins.get(name)
        if want is None:
            problems.append(f"{name} {have or 'missing'} (not pinned in python/constraints.txt)")
        elif have != want:
            problems.append(f"{name} {have or 'missing'} (pinned {want})")
    if p := companion_problem():
        problems.append(p)
    for p in problems:
        print(p)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
