"""Developer tool: copy TCDM's data (never its code) from a TCDM clone into ``raw_data/tcdm/``.

    python tools/vendor_tcdm_data.py --from ../shared/data/tcdm [--check]

What is copied is what the compiler reads, and nothing else: the task files of TCDM-50 (and
``dmanus_sim2real``), ``TASKS.md``, the table scene with ``common.xml`` and its scene meshes,
``robot_config.yaml``, the Adroit, D'Hand and D'Manus models with every mesh they load, and every
object model the task files name with its visual mesh and convex pieces. The file list comes from
the TCDM profile's own scene builder (``sources.tcdm_scene.build`` for each task file), so the copy
holds exactly the files a compile opens. Each folder's licence file is copied beside it; the
``README.md`` written there records source, licence, version and the sha256 of every file
(``tests/test_tcdm_data.py`` checks them). ``--check`` compares an existing copy against the clone
and changes nothing.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from task_compiler.hashing import sha256_file
from task_compiler.sources import tcdm, tcdm_data, tcdm_scene

REPO = Path(__file__).resolve().parent.parent
DEST = REPO / "raw_data" / "tcdm"

#: (folder, licence file, where it comes from, licence) for the README's provenance table
FOLDERS = (
    ("trajectories", "LICENSE.md", "TCDM (facebookresearch/TCDM) `trajectories/`: object trajectories from GRAB / ADROIT / animators, pre-grasps and planned approaches", "MIT"),
    ("tcdm/envs/assets/*.xml, *.yaml, environments, robots, objects", "LICENSE.md", "TCDM `tcdm/envs/assets`: table scene, physics defaults, robot and object models", "MIT"),
    ("tcdm/envs/assets/meshes/adroit, meshes/scene", "LICENSE.md", "TCDM `tcdm/envs/assets/meshes` (Adroit hand meshes, scene meshes)", "MIT"),
    (
        "tcdm/envs/assets/meshes/objects",
        "tcdm/envs/assets/meshes/objects/LICENSE",
        "object_sim (vikashplus/object_sim, a TCDM submodule): ContactDB / GRAB object meshes and convex pieces",
        "Apache-2.0",
    ),
    ("tcdm/envs/assets/meshes/robel", "tcdm/envs/assets/meshes/robel/LICENSE", "ROBEL (a TCDM submodule): D'Hand and D'Manus meshes", "Apache-2.0"),
    ("tcdm/envs/assets/meshes/dmanus_sim", "tcdm/envs/assets/meshes/dmanus_sim/LICENSE", "dmanus_sim (a TCDM submodule): D'Manus meshes", "Apache-2.0"),
    ("tcdm/envs/assets/meshes/YCB_sim", "tcdm/envs/assets/meshes/YCB_sim/LICENSE", "YCB_sim (a TCDM submodule): YCB cracker box and master chef can", "Apache-2.0"),
)
LICENCES = ("LICENSE.md",) + tuple(sorted({f[1] for f in FOLDERS} - {"LICENSE.md"}))
LEFT_OUT = (
    "TCDM's Python code (`tcdm/**/*.py`, `train.py`, `experiments/`): the project reads the data with its own code",
    "`tcdm/envs/assets/textures/` (2.6 MB): the TCDM profile strips textured materials (visual only; a bundle carries meshes, not images)",
    "`tcdm/envs/assets/robots/franka/` and `meshes/YCB_sim/textures/`: no TCDM-50 task loads them",
    "object models that no task file names (the cube and torus variants, ...), and the D'Hand / D'Manus meshes their models do not load",
    "`goal_renders/` videos: not read by the compiler",
)


def needed_files(src: Path) -> list[Path]:
    """Every file (relative to ``src``) that compiling the clone's task files opens, plus the
    robot models of all three TCDM robots and the licences."""
    a = tcdm_scene.assets(src)
    files: set[Path] = set()
    tasks = sorted((src / "trajectories").glob("*.npz"))
    for path in tasks:
        t = tcdm.load_tcdm_task(path)
        obj = "crackerbox" if t.object_name == "sim2real" else t.object_name  # TCDM's sim2real task: the cracker box
        scene = tcdm_scene.build(src, t.robot, obj, t.name.partition("_")[2])
        files.update(scene.files)
        files.add(path)
    for robot in tcdm.ROBOT_NQ:
        scene = tcdm_scene.build(src, robot, "banana", "pass1")
        files.update(scene.files)
    files |= {a / "robot_config.yaml", src / "trajectories" / "TASKS.md"}
    files |= {a / "meshes" / "scene" / n for n in ("wall.stl", "skyline.stl")}  # table.xml's assets (compiled, not drawn)
    files |= {src / lic for lic in LICENCES}
    return sorted(p.resolve().relative_to(src.resolve()) for p in files)


def _git_version(src: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        return f"commit {out}"
    except (OSError, subprocess.CalledProcessError):
        return "the reference copy's files as hashed below (no git metadata)"


def readme(rel: list[Path], root: Path, version: str) -> str:
    size = sum((root / p).stat().st_size for p in rel)
    lines = [
        "# raw_data/tcdm/",
        "",
        "TCDM's data, laid out as a TCDM clone lays it out, so that this folder and a `TCDM_ROOT` are",
        "interchangeable: the compiler reads `--tcdm-root`, then `TCDM_ROOT`, then this copy, and the",
        "manifest of every TCDM bundle records which one it read and whether its files match these hashes",
        "(`provenance.tcdm_data`). TCDM's Python code is not here; the compiler reads the data with its own",
        "code. Written by `tools/vendor_tcdm_data.py`; `tests/test_tcdm_data.py` checks every hash below.",
        "",
        f"Source: TCDM (Dasari, Gupta, Kumar, ICRA 2023; github.com/facebookresearch/TCDM with its asset submodules), {version}.",
        f"{len(rel)} files, {size / 1e6:.1f} MB.",
        "",
        "| folder | source | licence | licence file |",
        "|---|---|---|---|",
    ]
    lines += [f"| `{f}` | {s} | {lic} | `{lf}` |" for f, lf, s, lic in FOLDERS]
    lines += ["", "Left out, and why:", ""] + [f"- {x}" for x in LEFT_OUT]
    lines += ["", "## sha256", "", "```"]
    lines += [f"{sha256_file(root / p)}  {p.as_posix()}" for p in rel]
    lines += ["```", ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="src", required=True, help="a TCDM clone with its submodules")
    ap.add_argument("--check", action="store_true", help="compare raw_data/tcdm with the clone; write nothing")
    args = ap.parse_args()
    src = Path(args.src).resolve()
    rel = needed_files(src)
    if args.check:
        bad = [p for p in rel if not (DEST / p).is_file() or sha256_file(DEST / p) != sha256_file(src / p)]
        print(f"{len(rel)} files, {len(bad)} differ or missing" + "".join(f"\n  {p}" for p in bad))
        return 1 if bad else 0
    with tempfile.TemporaryDirectory(dir=DEST.parent) as tmp:
        stage = Path(tmp) / "tcdm"
        for p in rel:
            (stage / p).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / p, stage / p)
        (stage / tcdm_data.README).write_text(readme(rel, stage, _git_version(src)))
        if DEST.exists():
            shutil.rmtree(DEST)
        stage.rename(DEST)
    print(f"wrote {DEST.relative_to(REPO)}: {len(rel)} files, {sum((DEST / p).stat().st_size for p in rel) / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
