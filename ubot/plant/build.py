"""Build uBot-6 / uBot-7 into a Drake ``MultibodyPlant``.

The model text is generated (:func:`ubot.plant.generate.describe`) and parsed with
``pydrake.multibody.parsing.Parser`` in strict mode, so any parser warning is an
error.  Contact follows the project's measured settings: discrete SAP at a 1 ms
step (TAMSI is deprecated and tracks PD targets wrongly) with point contact, except
where both geometries are hydroelastic: the hands (compliant) on an ARcube's box
(rigid), whose pressure patch gives a grip torsional friction
(:data:`ubot.plant.generate.HAND_RUBBER`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import AddContactMaterial, Box, HalfSpace, ProximityProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlant, CoulombFriction, MultibodyPlant,
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import (ForceElementIndex, ModelInstanceIndex, PdControllerGains,
                                    PrismaticJoint, RevoluteJoint, RevoluteSpring)

from .generate import describe
from .layout import Layout, layout_for
from .specs import RobotSpec, get_spec

__all__ = ["revolute_springs", "plant_config", "AddUbot", "AddGround", "AddBoxObstacle", "UbotModel", "set_pd_gains", "default_pd_gains",
           "make_plant"]


class _NoDeformableHalfSpaceWarning(logging.Filter):
    """Drake warns, once per process, that a half space takes no part in *deformable*
    contact.  This project has no deformable bodies, so exactly that message is dropped."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "half spaces are not currently supported for deformable" not in record.getMessage()


logging.getLogger("drake").addFilter(_NoDeformableHalfSpaceWarning())


class _SdformatWarningsAsErrors(logging.Handler):
    """libsdformat reports some problems (a negative box size, replaced by a 1 m cube) only
    as a logged warning that strict parsing does not catch; while the robot is parsed,
    any such warning becomes a :class:`~ubot.plant.specs.SpecError`."""

    def __init__(self, robot: str):
        super().__init__(logging.WARNING)
        self.robot, self.messages = robot, []

    def emit(self, record: logging.LogRecord) -> None:
        if "SDFormat" in record.getMessage():
            self.messages.append(record.getMessage())

    def __enter__(self):
        logging.getLogger("drake").addHandler(self)
        return self

    def __exit__(self, *exc):
        logging.getLogger("drake").removeHandler(self)
        if self.messages and exc[0] is None:
            from .specs import SpecError

            raise SpecError(f"robot '{self.robot}': the SDFormat parser warned: {self.messages[0]}")


def plant_config(time_step: float = 1e-3) -> MultibodyPlantConfig:
    """``MultibodyPlantConfig`` with every field that matters set explicitly."""
    return MultibodyPlantConfig(
        time_step=time_step,
        discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback",
        penetration_allowance=1e-3,
        stiction_tolerance=1e-4,
        use_sampled_output_ports=False,
        adjacent_bodies_collision_filters=True,
    )


@dataclass
class UbotModel:
    """Handles to one robot inside a plant."""

    plant: MultibodyPlant
    instance: ModelInstanceIndex
    spec: RobotSpec
    layout: Layout
    actuated_joints: list[str] = field(default_factory=list)  # in actuator order
    sea_joints: list[str] = field(default_factory=list)
    _scratch: object = field(default=None, repr=False)  # a private context for kinematic queries

    def scratch_context(self):
        """A plant context owned by this model for kinematic computations (postures, solvers)."""
        if self._scratch is None:
            self._scratch = self.plant.CreateDefaultContext()
        return self._scratch

    @property
    def variant(self) -> str:
        return self.spec.variant

    @property
    def name(self) -> str:
        return self.plant.GetModelInstanceName(self.instance)

    def joint(self, name: str):
        return self.plant.GetJointByName(name, self.instance)

    def body(self, name: str):
        return self.plant.GetBodyByName(name, self.instance)

    def frame(self, name: str):
        return self.plant.GetFrameByName(name, self.instance)

    @property
    def base(self):
        return self.body("base")

    def spring_joint(self, name: str) -> RevoluteJoint:
        return self.joint(f"{name}_spring")

    def position_index(self, joint_name: str) -> int:
        """Index of a joint's position in this robot instance's position (and state) vector."""
        probe = np.zeros(self.plant.num_positions())
        probe[self.joint(joint_name).position_start()] = 1.0
        return int(np.argmax(self.plant.GetPositionsFromArray(self.instance, probe)))

    def velocity_index(self, joint_name: str) -> int:
        """Index of a joint's velocity in this robot instance's velocity vector."""
        probe = np.zeros(self.plant.num_velocities())
        probe[self.joint(joint_name).velocity_start()] = 1.0
        return int(np.argmax(self.plant.GetVelocitiesFromArray(self.instance, probe)))

    def set_joint_positions(self, context, positions: dict[str, float]) -> None:
        """Set output angles by name; for an SEA joint the motor takes the angle, the spring 0."""
        for name, q in positions.items():
            joint = self.joint(name)
            if isinstance(joint, PrismaticJoint):
                joint.set_translation(context, float(q))
            else:
                joint.set_angle(context, float(q))
            if name in self.sea_joints:
                self.spring_joint(name).set_angle(context, 0.0)

    def joint_output_angle(self, context, name: str) -> float:
        q = self.joint(name).get_angle(context)
        if name in self.sea_joints:
            q += self.spring_joint(name).get_angle(context)
        return q


def revolute_springs(plant: MultibodyPlant) -> dict[str, RevoluteSpring]:
    """Every ``RevoluteSpring`` of the plant, by the name of its joint."""
    out = {}
    for i in range(plant.num_force_elements()):
        element = plant.get_force_element(ForceElementIndex(i))
        if isinstance(element, RevoluteSpring):
            out[element.joint().name()] = element
    return out


def AddUbot(plant: MultibodyPlant, variant: str | RobotSpec = "ubot6", name: str | None = None) -> UbotModel:
    """Parse the generated SDFormat model of ``variant`` into ``plant`` (not yet finalized).

    Args:
        plant: an unfinalized plant.
        variant: ``"ubot6"``, ``"ubot7"`` or a (possibly modified) :class:`RobotSpec`.
        name: model instance name (default: the variant), to place two robots in one plant.
    Returns:
        A :class:`UbotModel` with handles to the instance, its spec and layout.
    """
    spec = get_spec(variant) if isinstance(variant, str) else variant
    description = describe(spec)
    if name is not None:
        description.name = name
    parser = Parser(plant)
    parser.SetStrictParsing()
    with _SdformatWarningsAsErrors(description.name):
        (instance,) = parser.AddModelsFromString(description.to_sdf(), "sdf")
    actuated = [j.name for j in description.joints if j.effort > 0]
    return UbotModel(plant, instance, spec, layout_for(spec), actuated_joints=actuated,
                     sea_joints=sorted(spec.seas))


def AddGround(plant: MultibodyPlant, mu: float = 1.0) -> None:
    """A flat floor (half-space z <= 0) with Coulomb friction ``mu``."""
    props = ProximityProperties()
    AddContactMaterial(dissipation=20.0, point_stiffness=2.0e5, friction=CoulombFriction(mu, mu),
                       properties=props)
    props.AddProperty("material", "relaxation_time", 0.002)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "ground", props)
    plant.RegisterVisualGeometry(plant.world_body(), RigidTransform([0, 0, -0.005]), Box(12, 12, 0.01),
                                 "ground_visual", np.array([0.85, 0.85, 0.8, 1.0]))


def AddBoxObstacle(plant: MultibodyPlant, obstacle, mu: float = 1.0, body=None) -> None:
    """Weld ``obstacle`` (a :class:`~ubot.diagrams.station.BoxObstacle`) to the world (its
    geometry on ``body``, a body welded to the world; default the world body itself)."""
    props = ProximityProperties()
    AddContactMaterial(dissipation=20.0, point_stiffness=2.0e5, friction=CoulombFriction(mu, mu),
                       properties=props)
    props.AddProperty("material", "relaxation_time", 0.002)
    X = RigidTransform(RotationMatrix.MakeZRotation(obstacle.yaw), list(obstacle.center))
    shape = Box(*obstacle.size)
    body = plant.world_body() if body is None else body
    plant.RegisterCollisionGeometry(body, X, shape, obstacle.name, props)
    plant.RegisterVisualGeometry(body, X, shape, f"{obstacle.name}_visual", np.array(obstacle.color))


def default_pd_gains(model: UbotModel) -> dict[str, tuple[float, float]]:
    """Implicit PD gains per actuated joint (wheels excluded: they are torque driven).

    kp gives the continuous torque at 3 degrees of error; kd = kp * 50 ms.
    """
    gains = {}
    for name in model.actuated_joints:
        if name.endswith("_wheel"):
            continue
        kp = model.spec.joint(name).continuous_torque / np.radians(3.0)
        gains[name] = (kp, 0.05 * kp)
    return gains


def set_pd_gains(model: UbotModel, gains: dict[str, tuple[float, float]] | None = None) -> None:
    """Put Drake's implicit PD (``PdControllerGains``) on the named actuators (before Finalize)."""
    gains = default_pd_gains(model) if gains is None else gains
    plant = model.plant
    for name, (kp, kd) in gains.items():
        plant.GetJointActuatorByName(name, model.instance).set_controller_gains(PdControllerGains(p=kp, d=kd))


def make_plant(variant: str = "ubot6", time_step: float = 1e-3, pd: bool = True, builder=None):
    """Convenience: a plant + scene graph with one robot on the floor.

    Returns ``(plant, scene_graph, model)``; the plant is finalized.
    """
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder() if builder is None else builder
    plant, scene_graph = AddMultibodyPlant(plant_config(time_step), builder)
    model = AddUbot(plant, variant)
    AddGround(plant)
    if pd:
        set_pd_gains(model)
    plant.Finalize()
    return plant, scene_graph, model
