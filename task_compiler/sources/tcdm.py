"""TCDM task files (``<object>_<task>.npz``) and the objects of a TCDM asset tree.

A task file holds object_translation (N, 3), object_orientation (N, 4 wxyz), length,
SIM_SUBSTEPS, DATA_SUBSTEPS and s_0 (a pickled dict: 'initialized' and 'motion_planned',
each {position, velocity}; position = robot qpos then the object's 6 joints: 3 slides and
3 hinges about x, y, z). The pickle is read with a restricted unpickler: numpy arrays and
plain containers only.
"""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from task_compiler.errors import DataNotFoundError, TaskCompilerError, TaskFileError

ENV_TCDM_ROOT = "TCDM_ROOT"
#: TCDM moves every object's root body to this pose when it builds a task (mj_models/objects.py,
#: ``object_generator``), whatever the object XML says (0.035): the object joints in ``s_0`` are
#: relative to it. The DAPG hammer has its own.
OBJECT_BASE_POSE = {"default": ((0.0, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0)), "dapghammer": ((0.0, -0.2, 0.035), (0.707388, 0.706825, 0.0, 0.0))}
ROBOT_PREFIXES = ("dhand", "dmanus")
ROBOT_NQ = {"adroit": 30, "dhand": 24, "dmanus": 16}
TCDM_LICENCE = "MIT (TCDM, facebookresearch); object trajectories from GRAB (non-commercial) / ADROIT / animators"


class _NumpyOnly(pickle.Unpickler):
    """Unpickler that allows numpy's array reconstruction and nothing else."""

    ALLOWED = {
        ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
        ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    }

    def find_class(self, module, name):
        if (module, name) in self.ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refused global {module}.{name}")


def restricted_load(data: bytes):
    return _NumpyOnly(io.BytesIO(data), encoding="latin1").load()


@dataclass(frozen=True)
class TcdmTask:
    path: Path
    name: str  # e.g. "banana_pass1"
    object_name: str
    robot: str
    object_pos: np.ndarray  # (N, 3) as stored (TCDM tracks the object's COM, xipos)
    object_quat: np.ndarray  # (N, 4) wxyz
    substeps: int
    initialized_qpos: np.ndarray  # robot + 6 object joints
    motion_planned_qpos: np.ndarray
    motion_planned_actions: np.ndarray | None

    @property
    def robot_qpos(self) -> np.ndarray:
        return self.initialized_qpos[: ROBOT_NQ[self.robot]]

    @property
    def object_qpos(self) -> np.ndarray:
        return self.initialized_qpos[ROBOT_NQ[self.robot] :]


def load_tcdm_task(path: str | Path) -> TcdmTask:
    path = Path(path)
    if not path.is_file():
        raise TaskFileError("TCDM task file not found", where=path, fix=f"point at <TCDM clone>/trajectories/<object>_<task>.npz (set {ENV_TCDM_ROOT})")
    try:
        with zipfile.ZipFile(path) as z:
            members = {n[:-4]: n for n in z.namelist() if n.endswith(".npy")}
            need = ["object_translation", "object_orientation", "s_0"]
            missing = [k for k in need if k not in members]
            if missing:
                raise TaskFileError(f"TCDM task file lacks '{missing[0]}'", where=path, fix="is this a TCDM trajectories/*.npz file?")
            arrays = {}
            for k in ("object_translation", "object_orientation", "SIM_SUBSTEPS", "length"):
                if k in members:
                    arrays[k] = np.load(io.BytesIO(z.read(members[k])), allow_pickle=False)
            raw = z.read(members["s_0"])
    except zipfile.BadZipFile:
        raise TaskFileError("not a readable .npz (truncated or corrupt)", where=path, fix="download the task file again") from None
    try:
        s0 = _load_object_npy(raw)
    except pickle.UnpicklingError as e:
        raise TaskFileError(f"s_0 refused by the restricted unpickler ({e})", where=path, fix="TCDM files hold only numpy arrays in s_0; this file is not one") from None
    name = path.stem
    first, _, rest = name.partition("_")
    robot = first if first in ROBOT_PREFIXES else "adroit"
    obj = rest if robot != "adroit" else first
    init, mp = s0["initialized"], s0["motion_planned"]
    return TcdmTask(
        path=path, name=name, object_name=obj, robot=robot,
        object_pos=np.asarray(arrays["object_translation"], dtype=float), object_quat=np.asarray(arrays["object_orientation"], dtype=float),
        substeps=int(arrays.get("SIM_SUBSTEPS", 10)),
        initialized_qpos=np.asarray(init["position"], dtype=float), motion_planned_qpos=np.asarray(mp["position"], dtype=float),
        motion_planned_actions=np.asarray(mp["actions"], dtype=float) if "actions" in mp else None,
    )


def _load_object_npy(raw: bytes):
    """Read a 0-d object .npy (s_0) with the restricted unpickler."""
    buf = io.BytesIO(raw)
    version = np.lib.format.read_magic(buf)
    if version == (1, 0):
        _shape, _fortran, dtype = np.lib.format.read_array_header_1_0(buf)
    else:
        _shape, _fortran, dtype = np.lib.format.read_array_header_2_0(buf)
    if dtype != object:
        raise pickle.UnpicklingError(f"s_0 has dtype {dtype}, expected a pickled dict")
    obj = restricted_load(buf.read())
    return obj.item() if isinstance(obj, np.ndarray) else obj


def tcdm_root(explicit: str | Path | None = None) -> Path:
    for cand in (explicit, os.environ.get(ENV_TCDM_ROOT)):
        if cand and (Path(cand) / "tcdm" / "envs" / "assets").is_dir():
            return Path(cand)
    raise DataNotFoundError("no TCDM asset tree", where=explicit or f"${ENV_TCDM_ROOT}", fix=f"pass --tcdm-root or set {ENV_TCDM_ROOT} to a TCDM clone (with its submodules)")


def object_xml(root: Path, object_name: str) -> Path:
    p = root / "tcdm" / "envs" / "assets" / "objects" / f"{object_name}.xml"
    if not p.is_file():
        raise DataNotFoundError(f"TCDM object '{object_name}' not found", where=p, fix="check the TCDM clone has its asset submodules")
    return p


def add_static_object(spec, root: Path, object_name: str, object_qpos: np.ndarray, prefix: str = "obj_") -> list[str]:
    """Attach the TCDM object's collision geoms to ``spec`` as a static body at the pose its 6
    joint values give; returns the geom names (to avoid)."""
    import mujoco

    from task_compiler.robots.mjcf import absolutize_assets

    path = object_xml(root, object_name)
    ospec = mujoco.MjSpec.from_file(str(path))
    absolutize_assets(ospec, path.parent)
    pos, quat = OBJECT_BASE_POSE.get(object_name, OBJECT_BASE_POSE["default"])
    ospec.body("object").pos = list(pos)
    ospec.body("object").quat = list(quat)
    model = ospec.compile()
    data = mujoco.MjData(model)
    if len(object_qpos) != model.nq:
        raise TaskCompilerError(f"object qpos has {len(object_qpos)} values, the TCDM object has {model.nq} joints", where=path)
    data.qpos[:] = object_qpos
    mujoco.mj_kinematics(model, data)
    body = ospec.body("object")
    bid = model.body("object").id
    for j in list(body.joints):
        ospec.delete(j)
    for g in list(body.geoms):
        if g.contype == 0 and g.conaffinity == 0 or (g.classname and g.classname.name == "object_visual"):
            ospec.delete(g)
    for tex in list(ospec.textures):
        ospec.delete(tex)
    for mat in list(ospec.materials):
        if mat.textures and any(mat.textures):
            mat.textures = [""] * len(mat.textures)
    frame = spec.worldbody.add_frame(pos=data.xpos[bid].tolist(), quat=data.xquat[bid].tolist())
    body.pos = [0, 0, 0]
    body.quat = [1, 0, 0, 0]
    frame.attach_body(body, prefix, "")
    return [g.name for g in spec.geoms if g.name.startswith(prefix)]
