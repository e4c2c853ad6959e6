"""Every shipped study's report JSON, written to a folder, or two such folders compared.

A move of code between modules must not change a report: write the reports before and after and
compare them. Wall-clock figures (the ``timing`` blocks: an MPC's worst solve time) are the only
part allowed to differ; everything else must be equal, value for value.

    python scripts/compare_reports.py write before/      # on the old checkout
    python scripts/compare_reports.py write after/       # on the new one
    python scripts/compare_reports.py compare before/ after/

Exit 0 when every report (and its exit code) is equal outside ``timing``, else 1 naming the first
difference of each report.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def shipped_studies() -> list[Path]:
    """The bundled default and every study under configs/ (vehicle files are not studies)."""
    studies = [ROOT / "quadctl" / "studies" / "default.yaml"]
    studies += sorted(p for p in (ROOT / "configs").rglob("*.yaml") if "vehicles" not in p.parts)
    return studies


def write(folder: Path) -> int:
    from quadctl.study import load_study

    folder.mkdir(parents=True, exist_ok=True)
    for path in shipped_studies():
        rep = load_study(path).report()
        name = str(path.relative_to(ROOT)).replace("/", "_")
        doc = {"exit_code": rep.exit_code, "report": rep.to_dict()}
        (folder / f"{name}.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        print(f"{name}: exit {rep.exit_code}")
    return 0


def _strip(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k != "timing"}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{where}.{k}: only in {'after' if k not in a else 'before'}"
            found = _first_difference(a[k], b[k], f"{where}.{k}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} against {len(b)} entries"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = _first_difference(x, y, f"{where}[{i}]")
            if found:
                return found
        return None
    return None if a == b else f"{where}: {a!r} against {b!r}"


def compare(before: Path, after: Path) -> int:
    names = sorted(p.name for p in before.glob("*.json"))
    missing = sorted({p.name for p in after.glob("*.json")} ^ set(names))
    bad = [f"{n}: in one folder only" for n in missing]
    for name in names:
        if name in missing:
            continue
        a = _strip(json.loads((before / name).read_text(encoding="utf-8")))
        b = _strip(json.loads((after / name).read_text(encoding="utf-8")))
        diff = _first_difference(a, b)
        if diff:
            bad.append(f"{name}: {diff}")
    for line in bad:
        print(line)
    print(f"{len(names) - len(bad)} of {len(names)} reports equal outside wall-clock timing")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write", help="write every shipped study's report JSON into FOLDER")
    w.add_argument("folder", type=Path)
    c = sub.add_parser("compare", help="compare two folders written by `write`")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    args = ap.parse_args()
    return write(args.folder) if args.cmd == "write" else compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
