"""Replay the reliability probes (docs/reliability.md) and print, per probe, held or broke.

    python bench/bench_faults.py [--jobs 2]

Each probe is a test that reproduces the fault as a user met it (the careless or hostile input,
the kill, the full disk) and asserts what must happen instead; this runs them with pytest and
maps their outcomes back to the probes. A probe holds when every test it names passes. The table
goes to stdout, the figures to ``bench/results/faults.json`` (with the command, date, commit and
machine). Several minutes on 2 cores: the sweep and planning probes train and plan for real.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from _common import REPO, Results

#: probe -> the tests that replay it
PROBES = {
    "cache clean on a folder that is not a cache deletes nothing": ["tests/test_faults.py::test_cache_clean_touches_only_what_is_provably_the_caches"],
    "a policy zip's pickled payload does not run (eval, --resume)": ["tests/test_train.py::test_loading_a_policy_runs_no_code_from_it"],
    "a MANO file's pickled payload does not run": ["tests/test_grab.py::test_mano_files_go_through_the_restricted_unpickler"],
    "a finished run is not trained over; --steps 0 / -5 refused": ["tests/test_train.py::test_a_finished_run_is_never_trained_over_silently"],
    "a sweep worker dies with its killed driver": ["tests/test_scale.py::test_killed_sweep_resumes_its_run_from_a_checkpoint"],
    "two runs on one run folder: the second refused": ["tests/test_train.py::test_one_run_per_folder_at_a_time"],
    "a full disk keeps the last good policy, no temporary file": ["tests/test_train.py::test_checkpoints_hold_their_last_update_and_resume_keeps_the_start"],
    "an edited manifest is refused (hash, values)": ["tests/test_bundle.py::test_the_manifest_is_hashed_and_its_values_checked"],
    "a mesh past 200k faces is refused before decomposition": ["tests/test_faults.py::test_mesh_files_that_are_damaged_empty_or_too_large_say_so"],
    "a sweep relaunched with more steps continues its runs": ["tests/test_scale.py::test_sweep_local_summary_and_relaunch"],
    "checkpoints hold the last update": ["tests/test_train.py::test_checkpoints_hold_their_last_update_and_resume_keeps_the_start"],
    "TensorBoard logs stay in the run folder on a resume from elsewhere": ["tests/test_train.py::test_a_resume_from_another_folder_logs_into_the_run"],
    "a resume keeps the run's start mode": ["tests/test_train.py::test_checkpoints_hold_their_last_update_and_resume_keeps_the_start"],
    "a policy evaluated on another task is said": ["tests/test_train.py::test_a_policy_evaluated_on_another_task_is_said"],
    "a NaN action is refused, not zeroed": ["tests/test_runtime.py::test_out_of_turn_steps_and_non_finite_actions_say_what_to_do"],
    "--eval-every 0 refused": ["tests/test_train.py::test_a_finished_run_is_never_trained_over_silently"],
    "user mistakes are one-line errors, not internal ones": [
        "tests/test_cli.py::test_user_mistakes_are_one_line_errors_not_internal_ones",
        "tests/test_adroit.py::test_malformed_demonstration_shapes_are_named",
        "tests/test_grab.py::test_a_pose_track_of_the_wrong_width_is_named",
        "tests/test_bundle.py::test_an_empty_reference_with_its_hash_redone_is_named",
    ],
    "wrong guidance corrected (mesh damage, empty STL, bounds, out-of-turn steps, Ctrl-C in train)": [
        "tests/test_faults.py::test_mesh_files_that_are_damaged_empty_or_too_large_say_so",
        "tests/test_train.py::test_ctrl_c_stops_training_and_says_what_is_kept",
        "tests/test_cli.py::test_user_mistakes_are_one_line_errors_not_internal_ones",
        "tests/test_runtime.py::test_out_of_turn_steps_and_non_finite_actions_say_what_to_do",
    ],
    "two compiles with --plan at once plan once": ["tests/test_plan.py::test_two_plans_of_one_bundle_at_once_write_one_version"],
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="pytest-xdist workers")
    args = ap.parse_args()
    nodes = sorted({n for ns in PROBES.values() for n in ns})
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "junit.xml"
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", str(args.jobs), f"--junitxml={report}", *nodes], cwd=REPO, env={**os.environ, "TASK_COMPILER_PROGRESS": "0"}
        )
        seconds = time.perf_counter() - t0
        outcome = {}
        for case in ET.parse(report).getroot().iter("testcase"):
            node = f"{case.get('file') or case.get('classname', '').replace('.', '/') + '.py'}::{case.get('name')}"
            bad = any(child.tag in ("failure", "error", "skipped") for child in case)
            outcome[node.replace("tests/tests/", "tests/")] = not bad
    rows = []
    for probe, ns in PROBES.items():
        held = all(outcome.get(n, False) for n in ns)
        rows.append({"probe": probe, "held": held, "tests": ns})
        print(f"{'held ' if held else 'BROKE'}  {probe}")
    n_held = sum(r["held"] for r in rows)
    print(f"{n_held} of {len(rows)} probes held ({seconds:.0f} s)")
    res = Results("faults", "Reliability", "The reliability probes of reliability.md, replayed (each probe: the tests that reproduce its fault)")
    res.add("probes held", f"{n_held}/{len(rows)}", "", f"{seconds:.0f} s")
    for r in rows:
        res.add(r["probe"], "held" if r["held"] else "BROKE")
    res.write(rows=rows)
    return 0 if n_held == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
