"""Mass properties from a watertight mesh, from convex parts, or scaled to a measured mass."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from task_compiler.errors import MeshError


@dataclass(frozen=True)
class MassProperties:
    """Rigid-body mass properties in the object frame.

    mass [kg]; com (3,) [m]; inertia (3, 3) about the com, object axes [kg m^2];
    volume [m^3]; density [kg/m^3] (mass / volume).
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    volume: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise MeshError(f"object mass {self.mass} kg is not positive", fix="check the mesh volume and density")
        ev = np.linalg.eigvalsh(self.inertia)
        if ev.min() <= 0 or ev[0] + ev[1] < ev[2] * (1 - 1e-9):
            raise MeshError(f"object inertia eigenvalues {ev} are not a physical inertia", fix="check the mesh is a closed solid")

    @property
    def density(self) -> float:
        return self.mass / self.volume

    def fullinertia(self) -> list[float]:
        """MuJoCo's fullinertia order: ixx iyy izz ixy ixz iyz."""
        i = self.inertia
        return [float(i[0, 0]), float(i[1, 1]), float(i[2, 2]), float(i[0, 1]), float(i[0, 2]), float(i[1, 2])]

    def scaled_to(self, mass: float) -> MassProperties:
        """Same shape and com, mass set to a measured value (uniform density assumed)."""
        return MassProperties(mass=float(mass), com=self.com, inertia=self.inertia * (mass / self.mass), volume=self.volume)

    def to_dict(self) -> dict:
        return {
            "mass": self.mass,
            "com": [float(x) for x in self.com],
            "inertia": self.fullinertia(),
            "volume": self.volume,
            "density": self.density,
        }


def from_mesh(mesh: trimesh.Trimesh, density: float) -> MassProperties:
    """Exact mass properties of a watertight mesh of uniform density [kg/m^3]."""
    if not mesh.is_watertight:
        raise MeshError("mass from a mesh needs a watertight mesh", fix="repair the mesh first")
    m = mesh.copy()
    m.density = density
    return MassProperties(mass=float(m.mass), com=np.asarray(m.center_mass, dtype=float), inertia=np.asarray(m.moment_inertia, dtype=float), volume=float(m.volume))


def from_parts(parts: list[trimesh.Trimesh], density: float) -> MassProperties:
    """Mass properties of the union-as-sum of parts (what MuJoCo does with per-geom density).

    Overlapping parts count twice: this is TCDM's behaviour, kept for fidelity.
    """
    props = [from_mesh(p, density) for p in parts]
    mass = sum(p.mass for p in props)
    com = sum(p.mass * p.com for p in props) / mass
    inertia = np.zeros((3, 3))
    for p in props:
        d = p.com - com
        inertia += p.inertia + p.mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return MassProperties(mass=mass, com=com, inertia=inertia, volume=sum(p.volume for p in props))
