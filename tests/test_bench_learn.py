"""bench_learn's kept copy: a learning run outlives the session's machine (synthetic run folders)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _fake_run(out: Path, steps: list[int]) -> None:
    ck = out / "checkpoints"
    ck.mkdir(parents=True)
    for n in steps:
        (ck / f"ppo_{n}_steps.zip").write_bytes(b"zip %d" % n)
        (ck / f"ppo_{n}_steps.json").write_text(json.dumps({"steps": n}))
    (ck / "latest.json").write_text(json.dumps({"steps": steps[-1], "checkpoint": f"ppo_{steps[-1]}_steps.zip"}))
    (out / "tb" / "ppo_1").mkdir(parents=True)
    (out / "tb" / "ppo_1" / "events.out.tfevents.1").write_bytes(b"events")


def test_keep_copies_the_newest_checkpoint_and_logs_and_restores_them(tmp_path):
    import bench_learn as bl

    out, kept = tmp_path / "work" / "runs" / "t", tmp_path / "kept" / "t"
    _fake_run(out, [500_000, 1_000_000])
    kept.parent.mkdir()
    bl.keep_run(out, kept)
    assert sorted(p.name for p in (kept / "checkpoints").iterdir()) == ["latest.json", "ppo_1000000_steps.json", "ppo_1000000_steps.zip"]
    assert (kept / "tb" / "ppo_1" / "events.out.tfevents.1").read_bytes() == b"events"
    assert not [p for p in kept.parent.iterdir() if p.name.startswith(".")]  # no temporary folder left

    # a second keep replaces the copy (the newest only)
    (out / "checkpoints" / "ppo_1500000_steps.zip").write_bytes(b"zip 1500000")
    (out / "checkpoints" / "ppo_1500000_steps.json").write_text("{}")
    bl.keep_run(out, kept)
    assert sorted(p.name for p in (kept / "checkpoints").glob("*.zip")) == ["ppo_1500000_steps.zip"]

    # a fresh machine: the run folder is seeded from the copy; one with checkpoints is left alone
    fresh = tmp_path / "fresh" / "runs" / "t"
    assert bl.restore_run(kept, fresh)
    assert (fresh / "checkpoints" / "ppo_1500000_steps.zip").read_bytes() == b"zip 1500000"
    assert not bl.restore_run(kept, out)
    assert (out / "checkpoints" / "ppo_500000_steps.zip").exists()
    assert not bl.restore_run(tmp_path / "nothing", tmp_path / "other")


def test_a_run_trained_on_another_bundle_is_refused(tmp_path):
    """A run folder (or its kept copy) from another bundle, a schema change's for one, is not
    scored as this bundle's run."""
    import bench_learn as bl

    from task_compiler.errors import TaskCompilerError

    bundle = tmp_path / "bundle"
    bundle.mkdir()
    (bundle / "manifest.json").write_text(json.dumps({"schema_version": 14, "build_key": "new"}))
    out = tmp_path / "runs" / "t"
    _fake_run(out, [250_000, 500_000])
    bl.same_bundle(out, bundle)  # no bundle recorded: nothing to compare
    for n, key in ((250_000, "new"), (500_000, "old")):
        (out / "checkpoints" / f"ppo_{n}_steps.json").write_text(json.dumps({"steps": n, "bundle": {"build_key": key}}))
    with pytest.raises(TaskCompilerError, match="trained on another bundle") as e:
        bl.same_bundle(out, bundle)
    assert "ppo_500000_steps.json" in str(e.value.where) and "aside" in e.value.fix
    (out / "checkpoints" / "ppo_500000_steps.json").write_text(json.dumps({"steps": 500_000, "bundle": {"build_key": "new"}}))
    bl.same_bundle(out, bundle)
    bl.same_bundle(tmp_path / "none", bundle)


def test_window_takes_the_newest_checkpoints_and_its_line_averages_them(tmp_path):
    import bench_learn as bl

    out = tmp_path / "runs" / "t"
    _fake_run(out, [500_000, 1_000_000, 9_500_000, 10_000_000, 1_500_000])  # 10M sorts before 1.5M by name
    assert [p.name for p in bl.window(out, 3)] == ["ppo_1500000_steps.zip", "ppo_9500000_steps.zip", "ppo_10000000_steps.zip"]
    assert len(bl.window(out, 9)) == 5
    assert bl.window(out, 0) == []
    line = bl.window_line("t", 10_000_000, [(9_000_000, 79.1, 0.0013), (9_500_000, 41.9, 0.0020), (10_000_000, 48.8, 0.0017)])
    assert "window of 3 checkpoints (9.0M-10.0M)" in line
    assert "success mean  56.6 %" in line and "(each: 79.1, 41.9, 48.8)" in line
    assert "error mean   1.67 mm" in line


def test_seeds_summary_averages_the_seeds_on_their_shared_checkpoints(tmp_path):
    import bench_learn as bl

    learn = tmp_path / "learn"
    learn.mkdir()

    def record(seed: int, every: int, success: list[float]) -> dict:
        rows = [{"steps": every * (i + 1) + seed, "success_pct": s, "error_mm": 1.0} for i, s in enumerate(success)]
        return {"task": "duck-lift", "seed": seed, "profile": "TCDM profile", "table4": {"success_pct": 100.0, "error_mm": 0.5}, "checkpoints": rows}

    # seed 0 checkpointed every 125k (its odd ones fall between seed 1's), seed 1 every 250k;
    # on the shared 250k steps seed 0 has 95 from the 2nd on, seed 1 reaches 95 at the 3rd: the mean reaches 90 at the 3rd
    (learn / "fast-duck-lift.json").write_text(json.dumps(record(0, 125_000, [0, 50, 99, 95, 99, 95, 99, 95, 99, 95, 99, 95])))
    (learn / "fast-duck-lift-seed1.json").write_text(json.dumps(record(1, 250_000, [10, 40, 85, 95, 100])))
    (learn / "fast-toothpaste-lift.json").write_text(json.dumps(record(0, 250_000, [10])))  # one seed: no summary
    for seed in (0, 1):  # another preset's seeds, named by its overrides: summarised under that preset only
        name = "fast-normalize_reward-true-duck-lift" + ("-seed1" if seed else "")
        (learn / f"{name}.json").write_text(json.dumps({**record(seed, 250_000, [0, 100]), "preset": "fast+normalize_reward=true"}))
    bl.seeds_summary(learn, "fast")
    assert sorted(p.name for p in learn.glob("seeds-*")) == ["seeds-fast-duck-lift.json"]
    bl.seeds_summary(learn, "fast+normalize_reward=true")
    other = json.loads((learn / "seeds-fast-normalize_reward-true-duck-lift.json").read_text())
    assert other["mean_success_pct"] == [0.0, 100.0] and other["preset"] == "fast+normalize_reward=true"
    rec = json.loads((learn / "seeds-fast-duck-lift.json").read_text())
    fig = {f["figure"]: f for f in rec["figures"]}
    assert rec["steps"] == [250_001, 500_001, 750_001, 1_000_001, 1_250_001]
    assert rec["mean_success_pct"] == [30.0, 67.5, 90.0, 95.0, 97.5]
    assert fig["steps to 90 % of Table 4's success, mean over the seeds"]["value"] == "0.75M"
    assert fig["mean of the last 5 shared checkpoints (0.25-1.25M), mean over the seeds"]["value"] == 76.0  # (86 + 66) / 2
    assert rec["seeds"] == [0, 1]


def test_a_task_outside_table4_gets_its_figures_without_the_papers(tmp_path):
    """dmanus-sim2real is not in Table 4: its record has no Table 4 figure and no steps to it, and
    keeps its checkpoints' figures; the seeds summary passes it over."""
    import bench_learn as bl

    assert bl.table4("dmanus-sim2real") is None and bl.table4("duck-lift") == (97.2, 0.0003)
    rows = [{"steps": s, "success_pct": p, "error_mm": 3.0} for s, p in ((500_000, 10.0), (1_000_000, 40.0))]
    rec = bl.section_record({"task": "dmanus-sim2real", "preset": "fast", "seed": 0, "table4": None, "checkpoints": rows, "steps_to_90pct_of_table4": None})
    names = [f["figure"] for f in rec["figures"]]
    assert not any("Table 4" in n for n in names)
    assert "success at 1M (checkpoint 1000000)" in names
    learn = tmp_path / "learn"
    learn.mkdir()
    for seed in (0, 1):
        (learn / f"fast-dmanus-sim2real{'-seed1' if seed else ''}.json").write_text(json.dumps({**rec, "seed": seed}))
    bl.seeds_summary(learn, "fast")
    assert not list(learn.glob("seeds-*"))


def test_held_needs_every_checkpoint_over_the_span_at_the_line():
    from bench_learn import held

    rows = [(252960, 40.0), (501840, 95.0), (750720, 92.0), (1003680, 91.0), (1252560, 96.0)]
    assert not held(rows[:4], 1_000_000, 90.0)  # 0.50-1.00M: 0.5M of span, not 1M
    assert held(rows[1:], 750_000, 90.0)  # 0.50-1.25M, every one at the line
    assert not held(rows, 1_000_000, 90.0)  # 0.25-1.25M spans 1M but starts at 40 %
    assert not held(rows[1:] + [(1501440, 89.9)], 250_000, 90.0)  # the newest below the line
    assert held(rows, 1_000_000, 40.0)


def test_run_names_say_what_differs_from_the_benchmarks_runs():
    from bench_learn import Variant, run_name

    assert run_name("duck-lift") == "duck-lift"  # the learning benchmark's PGDM run
    assert run_name("duck-lift", "fast") == "fast-duck-lift"
    assert run_name("duck-lift", "fast", Variant(robot="dhand", wrist_arm="franka")) == "fast-duck-lift-dhand-wrist-franka"
    assert run_name("duck-lift", "fast", Variant(fidelity="compiler", wrist_arm="franka", clearance=0.001, seed=2)) == "fast-duck-lift-compiler-wrist-franka-clearance-1mm-seed2"
    assert run_name("dmanus-crackerbox", "fast+normalize_reward=true", Variant(tcdm_start="rest")) == "fast-normalize_reward-true-dmanus-crackerbox-rest-start"
    assert run_name("dmanus-sim2real", "fast", Variant(wrist_arm="ur5", init_from="fast-dmanus-sim2real")) == "fast-dmanus-sim2real-wrist-ur5-from-fast-dmanus-sim2real"
    assert run_name("duck-lift", "fast", Variant(fidelity="compiler", wrist_arm="franka", curriculum=(20.0, 1_000_000))) == "fast-duck-lift-compiler-wrist-franka-curriculum-20x-1M"
    # a fine-tune of a fine-tune of a fine-tune: the parent's own parents as a digest, so that the name stays a folder name
    import hashlib

    from bench_learn import NAME_MAX

    stiff = "fast-dmanus-crackerbox-wrist-ur5-arm-servo-rest-start-retimed-curriculum"
    parent = f"{stiff}-2x-0.5M-from-{stiff}-10x-1M-from-fast-dmanus-crackerbox"
    v = Variant(wrist_arm="ur5", tcdm_start="rest", retime=True, init_from=parent, curriculum=(2.0, 500_000), wrist_servo="arm")
    assert run_name("dmanus-crackerbox", "fast", v) == f"{stiff}-2x-0.5M-from-{stiff}-2x-0.5M-etc-{hashlib.sha256(parent.encode()).hexdigest()[:8]}"
    assert len(run_name("dmanus-crackerbox", "fast", v)) <= NAME_MAX < len(f"{stiff}-2x-0.5M-from-{parent}")


def test_init_from_takes_the_runs_newest_checkpoint_kept_first(tmp_path):
    from bench_learn import init_checkpoint

    from task_compiler.errors import TaskCompilerError

    work, keep = tmp_path / "work", tmp_path / "keep"
    for folder, steps in ((work / "runs" / "a" / "checkpoints", (250000, 1000000, 500000)), (keep / "b" / "checkpoints", (750000,)), (work / "runs" / "b" / "checkpoints", (2000000,))):
        folder.mkdir(parents=True)
        for n in steps:
            (folder / f"ppo_{n}_steps.zip").write_bytes(b"")
    assert init_checkpoint("a", work, keep).name == "ppo_1000000_steps.zip"  # by steps, not by name
    assert init_checkpoint("b", work, keep).name == "ppo_750000_steps.zip"  # the kept copy first
    assert init_checkpoint("b", work, None).name == "ppo_2000000_steps.zip"
    assert init_checkpoint("fast-dmanus-crackerbox", work, keep).parent == REPO / "bench" / "results" / "learn" / "fast-dmanus-crackerbox" / "checkpoints"  # the committed copy
    with pytest.raises(TaskCompilerError, match="--init-from c: the run has no checkpoint"):
        init_checkpoint("c", work, keep)
