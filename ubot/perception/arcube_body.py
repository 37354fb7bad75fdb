"""ARcubes as Drake bodies (Sec. 5.1, Fig. 5.2): free bodies with box collision and the
textured tag mesh of :mod:`ubot.perception.tags`.

Mass variants (Fig. 5.2): *uniform*; mass at a *face*; mass at an *edge*.  An eccentric cube is
a light uniform shell plus a dense insert (a cube of a quarter of the edge) pressed against
the face, or into the edge between two adjacent faces; the spatial inertia is the sum of
the two solid boxes' inertias about the cube centre, so centre of mass and inertia are
consistent.

Total mass: :data:`DEFAULT_MASS` = 1.0 kg (the thesis gives none).  uBot-6 lifts it with both
hands at ~0.35 m in front of the shoulders with 9.81 * 1.0 * 0.35 / 2 = 1.7 N m per shoulder,
27% of the shoulder pitch's continuous 6.4 N m (Table 3.2); the eccentric insert is 60% of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, GeometryInstance, IllustrationProperties, Mesh, PerceptionProperties, ProximityProperties, RenderLabel, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.geometry import AddContactMaterial, AddRigidHydroelasticProperties

from ..belief.arcube import EDGE_LENGTH, FACE_NORMALS, ARCube
from .tags import cube_mesh, validate_labeling

__all__ = ["CubeMass", "ArcubeBody", "AddArcube", "cube_spatial_inertia", "DEFAULT_MASS", "MASS_KINDS"]

DEFAULT_MASS = 1.0  # kg
INSERT_FRACTION = 0.6
MASS_KINDS = ("uniform", "face", "edge")


@dataclass(frozen=True)
class CubeMass:
    """Mass distribution of Fig. 5.2: ``kind`` in uniform / face / edge; ``faces`` the face
    (one index) or edge (two adjacent face indices) that holds the insert."""

    kind: str = "uniform"
    faces: tuple[int, ...] = ()
    total: float = DEFAULT_MASS
    insert_fraction: float = INSERT_FRACTION

    def validate(self) -> None:
        if self.kind not in MASS_KINDS:
            raise ValueError(f"CubeMass.kind = {self.kind!r}: choose one of {MASS_KINDS}")
        want = {"uniform": 0, "face": 1, "edge": 2}[self.kind]
        if len(self.faces) != want or any(f not in range(6) for f in self.faces):
            raise ValueError(f"CubeMass(kind={self.kind!r}).faces = {self.faces}: needs {want} face index(es) in 0..5")
        if self.kind == "edge" and FACE_NORMALS[self.faces[0]] @ FACE_NORMALS[self.faces[1]] != 0:
            raise ValueError(f"CubeMass.faces = {self.faces}: an edge needs two adjacent faces")
        if not (np.isfinite(self.total) and 0.05 <= self.total <= 5.0):
            raise ValueError(f"CubeMass.total = {self.total} kg: choose a mass in [0.05, 5] kg")
        if not 0.0 <= self.insert_fraction < 1.0:
            raise ValueError(f"CubeMass.insert_fraction = {self.insert_fraction}: must be in [0, 1)")

    @classmethod
    def of(cls, cube: ARCube, total: float = DEFAULT_MASS) -> "CubeMass":
        """The variant an ATG model describes (``ARCube.mass_face``: None or a face)."""
        return cls("uniform", (), total) if cube.mass_face is None else cls("face", (int(cube.mass_face),), total)

    def com_offset(self, edge: float) -> np.ndarray:
        """Centre of mass in the cube frame [m]."""
        return self.insert_fraction * self._insert_position(edge) if self.kind != "uniform" else np.zeros(3)

    def _insert_position(self, edge: float) -> np.ndarray:
        a = edge / 4
        d = edge / 2 - a / 2
        return d * sum(FACE_NORMALS[f].astype(float) for f in self.faces) if self.faces else np.zeros(3)


def cube_spatial_inertia(mass: CubeMass, edge: float = EDGE_LENGTH) -> SpatialInertia:
    """Spatial inertia about the cube centre: shell (solid box) + insert (solid box, shifted)."""
    mass.validate()
    if mass.kind == "uniform":
        return SpatialInertia.SolidBoxWithMass(mass.total, edge, edge, edge)
    m1 = mass.total * mass.insert_fraction
    m0 = mass.total - m1
    a = edge / 4
    p = mass._insert_position(edge)
    shell = SpatialInertia.SolidBoxWithMass(m0, edge, edge, edge)
    insert = SpatialInertia(m1, np.zeros(3), UnitInertia.SolidBox(a, a, a)).Shift(-p)
    shell += insert
    return shell


@dataclass
class ArcubeBody:
    cube: ARCube
    mass: CubeMass
    body: object  # pydrake RigidBody
    instance: object  # ModelInstanceIndex
    label: RenderLabel


def _contact_props(mu: float) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(dissipation=20.0, point_stiffness=5.0e4, friction=CoulombFriction(mu, mu), properties=props)
    props.AddProperty("material", "relaxation_time", 0.002)
    return props


def AddArcube(plant: MultibodyPlant, cube: ARCube, name: str | None = None, mass: CubeMass | None = None,
              friction: float = 0.6, label: int | None = None) -> ArcubeBody:
    """Add ``cube`` to ``plant`` (before ``Finalize``) as a free body in its own model instance.

    Collision: the box (rigid hydroelastic: the hands grip it with pressure patches) plus a
    1 mm sphere at each corner (point contact on a box face gives one deepest point; the
    corners let it rest flat on a table).  Visual: the textured OBJ, with
    illustration and perception roles (the camera renders it); ``label`` (default: a fresh
    one per cube) marks its pixels in the label image.
    """
    validate_labeling(cube.labeling)
    mass = CubeMass.of(cube) if mass is None else mass
    mass.validate()
    if not (np.isfinite(friction) and 0.0 < friction <= 2.0):
        raise ValueError(f"AddArcube: friction = {friction} must be in (0, 2]")
    name = name or cube.name
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(name, instance, cube_spatial_inertia(mass, cube.edge))
    e = cube.edge
    props = _contact_props(friction)
    AddRigidHydroelasticProperties(props)  # the hands' compliant patches press on it; all else: point
    plant.RegisterCollisionGeometry(body, RigidTransform(), Box(e, e, e), f"{name}_box", props)
    for k, corner in enumerate(np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3)):
        plant.RegisterCollisionGeometry(body, RigidTransform(corner * (e / 2 - 1e-3)), Sphere(1e-3),
                                        f"{name}_corner{k}", _contact_props(friction))
    mesh = Mesh(str(cube_mesh(cube.labeling, e)))
    render_label = RenderLabel(int(label) if label is not None else 100 + int(instance))
    visual = GeometryInstance(RigidTransform(), mesh, f"{name}_visual")
    visual.set_illustration_properties(IllustrationProperties())  # colours from the MTL's texture
    perception = PerceptionProperties()
    perception.AddProperty("label", "id", render_label)
    visual.set_perception_properties(perception)
    plant.RegisterVisualGeometry(body, visual)
    return ArcubeBody(cube, mass, body, instance, render_label)
