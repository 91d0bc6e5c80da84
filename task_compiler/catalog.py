"""The TCDM-50 catalog: every benchmark task by id, with its object, robot and data sources.

Facts and where they come from:
- the 50 ids and TCDM-30 membership: TCDM's ``trajectories/TASKS.md`` (MIT);
- object, robot: the id itself (``dhand-<object>``, ``dmanus-<object>`` are D'Hand / D'Manus
  tasks, every other task is an Adroit task), as TCDM names its task files;
- trajectory source: 40 tasks from GRAB mocap (``<object>-<intent>[N]`` = GRAB sequence
  ``<object>_<intent>[_N]``; the subject is not recorded in TCDM's release: give the sequence
  file), 3 from ADROIT tele-op (door-open, hammer-strike, spheremedium-relocate), the 7
  D'Hand / D'Manus tasks from animators (TCDM ships only their compiled files);
- pre-grasp source: what the compiler uses for that raw data (MoCap for GRAB, Tele-Op for
  ADROIT, Labeled for the animated tasks: TCDM's s_0); Learned (GrabNet) is chosen per compile.
- the paper's per-task success and error: PGDM Table 4 (Dasari, Gupta, Kumar, "Learning
  Dexterous Manipulation from Exemplar Object Trajectories and Pre-Grasps", ICRA 2023, appendix):
  PGDM's final success (% of steps with the object within 1 cm of the reference, TCDM's metric)
  and mean object position error [m], 3 seeds, 50M steps; and the pre-grasp source the paper
  lists. The paper spells one id "dmanus-coffecan"; here it is dmanus-coffeecan.
"""

from __future__ import annotations

from dataclasses import dataclass

from task_compiler.constants import SUITES  # noqa: F401 - named once there, read (and re-exported) here
from task_compiler.errors import TaskCompilerError
from task_compiler.types import TaskId

TRAJECTORY_SOURCES = ("grab", "adroit", "animator")
PREGRASP_SOURCES = ("MoCap", "Tele-Op", "Labeled", "Learned")

# TCDM-30, in TASKS.md's order
_TCDM30 = (
    "headphones-pass1", "elephant-pass1", "eyeglasses-pass1", "flute-pass1", "banana-pass1", "hand-inspect1",
    "binoculars-pass1", "stanfordbunny-inspect1", "toruslarge-inspect1", "alarmclock-see1", "fryingpan-cook2",
    "airplane-fly1", "cup-drink1", "scissors-use1", "cup-pour1", "mug-drink3", "waterbottle-shake1", "flashlight-on2",
    "wineglass-toast1", "piggybank-use1", "wineglass-drink2", "lightbulb-pass1", "wineglass-drink1", "mouse-use1",
    "knife-chop1", "airplane-pass1", "duck-inspect1", "hammer-use1", "stamp-stamp1", "train-play1",
)  # fmt: skip
# the other 20 of TCDM-50
_GRAB_LIFT = ("toothpaste-lift", "watch-lift", "toothbrush-lift", "stapler-lift", "mouse-lift", "waterbottle-lift",
              "spheremedium-lift", "alarmclock-lift", "flashlight-lift", "duck-lift")  # fmt: skip
_ANIMATED = ("dhand-waterbottle", "dhand-alarmclock", "dhand-cup", "dhand-elephant", "dhand-binoculars", "dmanus-crackerbox", "dmanus-coffeecan")
_ADROIT = ("spheremedium-relocate", "door-open", "hammer-strike")

#: PGDM Table 4 (ICRA 2023, appendix): task -> (success %, object error [m], the paper's pre-grasp source)
TABLE4 = {
    "airplane-fly1": (71.7, 6.66e-03, "MoCap"),
    "airplane-pass1": (60.7, 2.69e-03, "MoCap"),
    "alarmclock-lift": (41.8, 7.39e-03, "MoCap"),
    "alarmclock-see1": (85.7, 1.39e-03, "Labeled"),
    "banana-pass1": (99.7, 4.11e-04, "MoCap"),
    "binoculars-pass1": (74.3, 2.35e-03, "MoCap"),
    "cup-drink1": (97.6, 3.66e-04, "MoCap"),
    "cup-pour1": (83.1, 8.80e-04, "MoCap"),
    "dhand-alarmclock": (84.8, 8.85e-04, "Labeled"),
    "dhand-binoculars": (13.7, 3.80e-02, "Labeled"),
    "dhand-cup": (85.5, 3.13e-03, "Labeled"),
    "dhand-elephant": (10.0, 4.19e-02, "Labeled"),
    "dhand-waterbottle": (70.1, 2.48e-03, "Labeled"),
    "dmanus-coffeecan": (62.9, 1.46e-03, "Labeled"),
    "dmanus-crackerbox": (98.0, 6.28e-04, "Labeled"),
    "door-open": (92.2, 5.02e-04, "Tele-Op"),
    "duck-inspect1": (99.3, 3.94e-04, "Labeled"),
    "duck-lift": (97.2, 3.00e-04, "MoCap"),
    "elephant-pass1": (50.5, 1.58e-02, "MoCap"),
    "eyeglasses-pass1": (39.4, 1.73e-02, "MoCap"),
    "flashlight-lift": (97.1, 6.53e-04, "MoCap"),
    "flashlight-on2": (94.9, 5.13e-04, "MoCap"),
    "flute-pass1": (65.3, 7.71e-03, "MoCap"),
    "fryingpan-cook2": (98.7, 3.75e-04, "MoCap"),
    "hammer-strike": (64.0, 2.50e-03, "Tele-Op"),
    "hammer-use1": (99.3, 4.11e-04, "MoCap"),
    "hand-inspect1": (97.1, 1.02e-03, "MoCap"),
    "headphones-pass1": (55.3, 1.14e-02, "MoCap"),
    "knife-chop1": (93.4, 7.30e-04, "MoCap"),
    "lightbulb-pass1": (43.7, 3.13e-02, "MoCap"),
    "mouse-lift": (57.2, 6.39e-03, "MoCap"),
    "mouse-use1": (21.7, 2.82e-03, "MoCap"),
    "mug-drink3": (35.4, 1.39e-02, "MoCap"),
    "piggybank-use1": (1.6, 6.06e-03, "MoCap"),
    "scissors-use1": (87.4, 8.12e-04, "MoCap"),
    "spheremedium-lift": (100.0, 1.61e-04, "MoCap"),
    "spheremedium-relocate": (97.3, 3.68e-04, "Tele-Op"),
    "stamp-stamp1": (44.9, 1.18e-02, "MoCap"),
    "stanfordbunny-inspect1": (86.2, 2.88e-03, "Labeled"),
    "stapler-lift": (60.8, 5.16e-03, "MoCap"),
    "toothbrush-lift": (100.0, 3.03e-04, "MoCap"),
    "toothpaste-lift": (100.0, 2.80e-04, "MoCap"),
    "toruslarge-inspect1": (70.7, 5.15e-03, "MoCap"),
    "train-play1": (99.5, 2.78e-04, "MoCap"),
    "watch-lift": (97.8, 5.99e-04, "MoCap"),
    "waterbottle-lift": (51.2, 1.74e-03, "MoCap"),
    "waterbottle-shake1": (92.4, 1.03e-03, "MoCap"),
    "wineglass-drink1": (99.8, 1.82e-04, "MoCap"),
    "wineglass-drink2": (100.0, 1.94e-04, "MoCap"),
    "wineglass-toast1": (92.1, 1.04e-03, "MoCap"),
}
TABLE4_CITATION = "PGDM Table 4 (Dasari, Gupta, Kumar, ICRA 2023): PGDM's success and error, 3 seeds, 50M steps"


@dataclass(frozen=True)
class CatalogTask:
    """One benchmark task.

    grab_sequence: GRAB's file stem (``flute_pass_1``) for GRAB tasks, else None.
    tcdm_file: TCDM's compiled task file name (``flute_pass1.npz``); door-open's is not in the
      public release's trajectories, so it compiles from ADROIT data only.
    paper: (success %, object error [m]) of PGDM in the paper's Table 4 (see TABLE4).
    paper_pregrasp: the pre-grasp source Table 4 lists (MoCap, Labeled, Tele-Op).
    """

    id: TaskId
    object: str
    robot: str
    trajectory: str
    pregrasp: str
    suites: tuple[str, ...]
    grab_sequence: str | None
    tcdm_file: str | None
    paper: tuple[float, float] | None = None
    paper_pregrasp: str | None = None

    @property
    def tcdm30(self) -> bool:
        return "tcdm30" in self.suites


def _grab_sequence(tid: str) -> str:
    obj, _, intent = tid.partition("-")
    head = intent.rstrip("0123456789")
    num = intent[len(head) :]
    return f"{obj}_{head}_{num}" if num else f"{obj}_{head}"


def _build() -> dict[str, CatalogTask]:
    out: dict[str, CatalogTask] = {}
    for tid in _TCDM30 + _GRAB_LIFT:
        suites = ("tcdm30", "tcdm50") if tid in _TCDM30 else ("tcdm50",)
        out[tid] = CatalogTask(TaskId(tid), tid.split("-")[0], "adroit", "grab", "MoCap", suites, _grab_sequence(tid), tid.replace("-", "_") + ".npz")
    for tid in _ANIMATED:
        robot, _, obj = tid.partition("-")
        out[tid] = CatalogTask(TaskId(tid), obj, robot, "animator", "Labeled", ("tcdm50",), None, tid.replace("-", "_") + ".npz")
    for tid in _ADROIT:
        obj = {"door-open": "door", "hammer-strike": "hammer", "spheremedium-relocate": "spheremedium"}[tid]
        tcdm = None if tid == "door-open" else tid.replace("-", "_") + ".npz"
        out[tid] = CatalogTask(TaskId(tid), obj, "adroit", "adroit", "Tele-Op", ("tcdm50",), None, tcdm)
    return out


def _with_table4(tasks: dict[str, CatalogTask]) -> dict[str, CatalogTask]:
    from dataclasses import replace

    return {tid: replace(t, paper=TABLE4[tid][:2], paper_pregrasp=TABLE4[tid][2]) if tid in TABLE4 else t for tid, t in tasks.items()}


CATALOG: dict[str, CatalogTask] = _with_table4(_build())


def get(task: str) -> CatalogTask:
    tid = str(TaskId.parse(task))
    if tid not in CATALOG:
        raise TaskCompilerError(f"'{tid}' is not a TCDM task", fix="task-compiler list --catalog shows the 50 ids")
    return CATALOG[tid]


def suite(name: str) -> list[CatalogTask]:
    if name not in SUITES:
        raise TaskCompilerError(f"suite '{name}' unknown", fix=f"known: {', '.join(SUITES)}")
    return [t for t in CATALOG.values() if name in t.suites]


def table() -> str:
    """The catalog as a text table (``task-compiler list --catalog``)."""
    rows = [("task", "object", "robot", "trajectory", "pre-grasp", "TCDM-30", "GRAB sequence", "paper (Table 4)")]
    for t in CATALOG.values():
        paper = "not entered" if t.paper is None else f"{t.paper[0]:g} % / {t.paper[1] * 1000:.2f} mm"
        rows.append((str(t.id), t.object, t.robot, t.trajectory, t.pregrasp, "yes" if t.tcdm30 else "", t.grab_sequence or "", paper))
    w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(r)).rstrip() for r in rows)
