"""docs/benchmarks.md, rendered from the benches' results files (``bench/results/**/*.json``).

    python bench/report.py            # write docs/benchmarks.md (make bench-report)
    python bench/report.py --check    # exit 1 when docs/benchmarks.md differs from the results

Every figure in the page comes from a results file that a bench wrote (``_common.Results``), with
the command that wrote it, the date, commit, machine and versions; nothing in it is typed by hand.
A results file without ``figures`` (a bench's raw log) is left out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from _common import REPO, RESULTS, SECTIONS, load

PAGE = REPO / "docs" / "benchmarks.md"

INTRO = """\
# Benchmarks

Rendered by `make bench-report` from `bench/results/`: each table is one results file, written by
the command above it, with the date, commit, machine and versions it ran with. These VMs differ in
speed by up to 3-4x from one to the next and the hypervisor steals CPU at times, so a throughput
figure is held only against a baseline measured in the same run. `make bench` runs the quick
benches; the learning benchmarks take hours (run them with `nohup ... &`; they resume). What the
learning figures mean: [learning.md](learning.md); the parity method: [parity.md](parity.md).
"""

VERSIONS = (("python", "Python"), ("mujoco", "MuJoCo"), ("torch", "torch"), ("stable-baselines3", "SB3"), ("numpy", "NumPy"))


def value_text(row: dict) -> str:
    v, unit = row["value"], row.get("unit", "")
    if isinstance(v, bool):
        text = "yes" if v else "no"
    elif isinstance(v, float):
        text = f"{v:.4g}"
    else:
        text = str(v)
    if unit:
        text += unit if unit == "x" else f" {unit}"
    if row.get("note"):
        text += f" ({row['note']})"
    return text


def provenance(rec: dict) -> str:
    ver = rec.get("versions", {})
    vs = ", ".join(f"{label} {ver[k]}" for k, label in VERSIONS if ver.get(k))
    cpu = f"{rec['cpu']}, " if rec.get("cpu") else ""
    load = f"; load {rec['load']}" if "load" in rec else ""
    return f"`{rec['command']}` on {rec['date']}, commit {rec['commit']}; {cpu}{rec['machine']}{load}; {vs}"


def cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def results_files(root: Path = RESULTS) -> list[tuple[Path, dict]]:
    out = []
    for path in sorted(root.rglob("*.json")):
        rec = load(path)
        if isinstance(rec, dict) and rec.get("figures"):
            if rec.get("section") not in SECTIONS:
                raise SystemExit(f"{path}: section {rec.get('section')!r} is not one of bench/_common.SECTIONS; fix the bench that wrote it")
            out.append((path, rec))
    return out


def render(root: Path = RESULTS) -> str:
    files = results_files(root)
    lines = [INTRO]
    for section in SECTIONS:
        mine = [(p, r) for p, r in files if r["section"] == section]
        if not mine:
            continue
        lines += [f"## {section}", ""]
        for path, rec in mine:
            rel = path.relative_to(REPO).as_posix() if path.is_relative_to(REPO) else path.name
            lines += [f"### {rec.get('title') or path.stem}", "", f"{provenance(rec)}. Data: `{rel}`.", "", "| figure | value |", "|---|---|"]
            lines += [f"| {cell(row['figure'])} | {cell(value_text(row))} |" for row in rec["figures"]]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when docs/benchmarks.md is not the rendered results")
    args = ap.parse_args()
    text = render()
    if args.check:
        if not PAGE.is_file() or PAGE.read_text() != text:
            sys.exit(f"{PAGE.relative_to(REPO)} differs from bench/results: run make bench-report")
        print(f"{PAGE.relative_to(REPO)} is the rendered results")
        return
    tmp = PAGE.with_name(f".{PAGE.name}.tmp")
    tmp.write_text(text)
    tmp.replace(PAGE)
    print(f"wrote {PAGE.relative_to(REPO)} from {len(results_files())} results files")


if __name__ == "__main__":
    main()
