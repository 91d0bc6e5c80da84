"""Object mass: exact watertight mesh vs coacd hulls vs one convex hull, per procedural object.

    python bench/bench_mass.py [--threshold 0.05]

TCDM let MuJoCo sum its convex pieces at 1250 kg/m^3; on concave objects the hulls
overlap and over-fill the mesh. The compiler's default (mass_from = "mesh") writes
the exact mass; "hulls" keeps TCDM's behaviour.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _common import Results

from task_compiler.objects.build import build_object
from task_compiler.objects.primitives import build_primitive
from task_compiler.types import ObjectSpec

OBJECTS = [
    ("sphere r 4 cm", "sphere", {"radius": 0.04}),
    ("crackerbox", "box", {"size": [0.060, 0.158, 0.210]}),
    ("coffeecan", "cylinder", {"radius": 0.051, "height": 0.140}),
    ("capsule", "capsule", {"radius": 0.02, "length": 0.08}),
    ("pyramid", "pyramid", {"base": [0.08, 0.06], "height": 0.07}),
    ("torus", "torus", {"major_radius": 0.05, "minor_radius": 0.015}),
    ("mug body (cup)", "cup", {"radius": 0.04, "height": 0.09, "wall": 0.006}),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threshold", type=float, default=0.05)
    args = ap.parse_args()
    print(f"coacd threshold {args.threshold}, density 1250 kg/m^3")
    res = Results("mass", "Compiling", f"Object mass: the mass written into the scene against the exact mesh mass (coacd threshold {args.threshold}, 1250 kg/m^3)")
    rows = []
    print(f"{'object':16s} {'exact g':>9s} {'written g':>9s} {'err %':>7s} {'hulls':>5s} {'hulls g':>9s} {'+%':>7s} {'1 hull g':>9s} {'+%':>7s} {'coacd s':>8s}")
    for label, shape, params in OBJECTS:
        spec = ObjectSpec(name=label, shape=shape, params=params, threshold=args.threshold)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            info = build_object(spec, Path(tmp))
            dt = time.perf_counter() - t0
        mesh = build_primitive(spec)
        exact = mesh.volume * 1250
        scene = info["mass_properties"]["mass"]
        hulls = info["hulls_mass"]
        single = mesh.convex_hull.volume * 1250
        print(
            f"{label:16s} {exact * 1e3:9.1f} {scene * 1e3:9.1f} {100 * (scene / exact - 1):7.2f} {len(info['parts']):5d} "
            f"{hulls * 1e3:9.1f} {100 * (hulls / exact - 1):7.1f} {single * 1e3:9.1f} {100 * (single / exact - 1):7.1f} {dt:8.2f}"
        )
        rows.append({"object": label, "exact_g": exact * 1e3, "written_g": scene * 1e3, "hulls": len(info["parts"]), "hulls_g": hulls * 1e3, "one_hull_g": single * 1e3, "coacd_s": dt})
        res.add(f"{label}: written vs exact mass", 100 * (scene / exact - 1), "%", f"TCDM's hull sum {100 * (hulls / exact - 1):+.1f} % over {len(info['parts'])} hulls")
    res.write(threshold=args.threshold, rows=rows)


if __name__ == "__main__":
    main()
