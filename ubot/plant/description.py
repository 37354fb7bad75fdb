"""A small kinematic-tree description with SDFormat and URDF writers.

:mod:`ubot.plant.generate` fills a :class:`RobotDescription` from the
specifications; this module only knows how to write one out.  Drake parses the
SDFormat text (:mod:`ubot.plant.build`); the URDF text is for other tools
(``ubot export``).  Both carry Drake's extensions (``drake:`` tags) for proximity
properties, rotor inertia, gear ratio, coupler (mimic) joints and the self-collision
filter group.  SDFormat also carries the SEA springs; URDF has no element for a
joint spring, so there the spring is recorded as a comment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

__all__ = ["Box", "Sphere", "Cylinder", "Geometry", "Inertial", "Link", "Joint", "Frame",
           "RobotDescription", "box_inertia", "cylinder_inertia", "sphere_inertia"]


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Sphere:
    radius: float


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along its local z axis (SDFormat and URDF convention)."""

    radius: float
    length: float


@dataclass(frozen=True)
class Contact:
    """Proximity properties under SAP: point contact, and optionally a compliant hydroelastic
    body (used where the other geometry is rigid hydroelastic)."""

    mu: float
    stiffness: float = 2.0e5  # [N/m]
    dissipation: float = 20.0  # Hunt-Crossley [s/m]
    relaxation_time: float = 0.002  # SAP [s]
    #: [Pa]: a compliant hydroelastic body against rigid hydroelastic ones (a patch, so torsional
    #: friction); point contact against everything else.  None: point contact only
    hydroelastic_modulus: float | None = None
    resolution_hint: float = 0.01  # [m], the compliant mesh's


@dataclass(frozen=True)
class Geometry:
    name: str
    shape: Box | Sphere | Cylinder
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float, float] = (0.7, 0.7, 0.72, 1.0)
    contact: Contact | None = None  # None: visual only


@dataclass(frozen=True)
class Inertial:
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]  # principal moments about the COM, link axes


def box_inertia(m: float, size) -> tuple[float, float, float]:
    x, y, z = size
    return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)


def cylinder_inertia(m: float, r: float, length: float, axis: str = "z") -> tuple[float, float, float]:
    axial, perp = m * r * r / 2, m * (3 * r * r + length * length) / 12
    return tuple(axial if ax == axis else perp for ax in "xyz")  # type: ignore[return-value]


def sphere_inertia(m: float, r: float) -> tuple[float, float, float]:
    i = 0.4 * m * r * r
    return (i, i, i)


@dataclass
class Link:
    name: str
    inertial: Inertial
    visuals: list[Geometry] = field(default_factory=list)
    collisions: list[Geometry] = field(default_factory=list)


@dataclass
class Joint:
    """``type`` is revolute, continuous, prismatic or fixed.

    ``xyz``/``rpy`` place the joint frame in the parent link; the child link's frame is
    the joint frame.  ``effort`` > 0 makes the joint actuated.
    """

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float | None = None
    upper: float | None = None
    velocity: float | None = None
    effort: float = 0.0
    damping: float = 0.0
    spring_stiffness: float = 0.0
    rotor_inertia: float = 0.0
    gear_ratio: float = 1.0
    mimic: tuple[str, float, float] | None = None  # (joint, multiplier, offset)


@dataclass(frozen=True)
class Frame:
    name: str
    link: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class RobotDescription:
    name: str
    links: list[Link] = field(default_factory=list)
    joints: list[Joint] = field(default_factory=list)
    frames: list[Frame] = field(default_factory=list)
    self_collision: bool = False
    comment: str = ""

    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(f"robot '{self.name}' has no link '{name}'")

    def validate(self) -> None:
        names = [link.name for link in self.links]
        if len(set(names)) != len(names):
            raise ValueError(f"robot '{self.name}': duplicate link names")
        known = set(names)
        children = set()
        for j in self.joints:
            for end in (j.parent, j.child):
                if end not in known:
                    raise ValueError(f"robot '{self.name}' joint '{j.name}': link '{end}' does not exist")
            if j.child in children:
                raise ValueError(f"robot '{self.name}' joint '{j.name}': link '{j.child}' has two parents")
            children.add(j.child)
            if j.lower is not None and j.upper is not None and not j.lower < j.upper:
                raise ValueError(f"robot '{self.name}' joint '{j.name}': limits "
                                 f"[{j.lower}, {j.upper}] are upside down")
        for link in self.links:
            if not (math.isfinite(link.inertial.mass) and link.inertial.mass > 0):
                raise ValueError(f"robot '{self.name}' link '{link.name}': field 'mass' = "
                                 f"{link.inertial.mass!r} must be > 0")

    # ------------------------------------------------------------------ SDFormat
    def to_sdf(self) -> str:
        self.validate()
        out = ['<?xml version="1.0"?>', f"<!-- {self.comment} -->" if self.comment else "",
               '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
               f"<model name={quoteattr(self.name)}>"]
        parent_joint = {j.child: j for j in self.joints}
        for link in self.links:
            out.append(f"  <link name={quoteattr(link.name)}>")
            if link.name in parent_joint:
                out.append(f'    <pose relative_to={quoteattr(parent_joint[link.name].name)}>0 0 0 0 0 0</pose>')
            out.append(_sdf_inertial(link.inertial))
            for g in link.visuals:
                out.append(_sdf_geometry("visual", g))
            for g in link.collisions:
                out.append(_sdf_geometry("collision", g))
            out.append("  </link>")
        for f in self.frames:
            out.append(f'  <frame name={quoteattr(f.name)} attached_to={quoteattr(f.link)}>'
                       f'<pose relative_to={quoteattr(f.link)}>{_fmt(f.xyz)} {_fmt(f.rpy)}</pose></frame>')
        for j in self.joints:
            out.append(_sdf_joint(j))
        if not self.self_collision:
            out.append(_filter_group(self.links))
        out += ["</model>", "</sdf>", ""]
        return "\n".join(line for line in out if line != "")

    # ------------------------------------------------------------------ URDF
    def to_urdf(self) -> str:
        self.validate()
        out = ['<?xml version="1.0"?>', f"<!-- {self.comment} -->" if self.comment else "",
               f'<robot name={quoteattr(self.name)} xmlns:drake="http://drake.mit.edu">']
        for link in self.links:
            out.append(f"  <link name={quoteattr(link.name)}>")
            out.append(_urdf_inertial(link.inertial))
            for g in link.visuals:
                out.append(_urdf_geometry("visual", g))
            for g in link.collisions:
                out.append(_urdf_geometry("collision", g))
            out.append("  </link>")
        for f in self.frames:
            out.append(f'  <frame name={quoteattr(f.name)} link={quoteattr(f.link)} '
                       f'xyz="{_fmt(f.xyz)}" rpy="{_fmt(f.rpy)}"/>')
        for j in self.joints:
            out.append(_urdf_joint(j))
        for j in self.joints:
            if j.effort > 0:
                out.append(
                    f'  <transmission type="SimpleTransmission" name={quoteattr(j.name + "_trans")}>\n'
                    f'    <actuator name={quoteattr(j.name)}>\n'
                    f'      <drake:rotor_inertia value="{j.rotor_inertia:.9g}"/>\n'
                    f'      <drake:gear_ratio value="{j.gear_ratio:.9g}"/>\n'
                    f'    </actuator>\n'
                    f'    <joint name={quoteattr(j.name)}/>\n'
                    f'    <mechanicalReduction>1</mechanicalReduction>\n'
                    f'  </transmission>')
        if not self.self_collision:
            out.append(_filter_group(self.links, urdf=True))
        out += ["</robot>", ""]
        return "\n".join(line for line in out if line != "")


def _fmt(v) -> str:
    return " ".join(f"{float(x):.15g}" for x in v)


def _shape_sdf(s) -> str:
    if isinstance(s, Box):
        return f"<box><size>{_fmt(s.size)}</size></box>"
    if isinstance(s, Sphere):
        return f"<sphere><radius>{s.radius:.9g}</radius></sphere>"
    return f"<cylinder><radius>{s.radius:.9g}</radius><length>{s.length:.9g}</length></cylinder>"


def _shape_urdf(s) -> str:
    if isinstance(s, Box):
        return f'<box size="{_fmt(s.size)}"/>'
    if isinstance(s, Sphere):
        return f'<sphere radius="{s.radius:.9g}"/>'
    return f'<cylinder radius="{s.radius:.9g}" length="{s.length:.9g}"/>'


def _proximity(c: Contact, urdf: bool = False) -> str:
    """Drake's proximity tags: SDFormat puts each value in the element, URDF in its ``value``."""
    values = [("mu_dynamic", c.mu), ("mu_static", c.mu), ("point_contact_stiffness", c.stiffness),
              ("hunt_crossley_dissipation", c.dissipation), ("relaxation_time", c.relaxation_time)]
    if c.hydroelastic_modulus is not None:
        values += [("hydroelastic_modulus", c.hydroelastic_modulus), ("mesh_resolution_hint", c.resolution_hint)]
    tag = (lambda k, v: f'<drake:{k} value="{v:.9g}"/>') if urdf else (lambda k, v: f"<drake:{k}>{v:.9g}</drake:{k}>")
    return ("<drake:proximity_properties>" + "".join(tag(k, v) for k, v in values)
            + ("" if c.hydroelastic_modulus is None else "<drake:compliant_hydroelastic/>")
            + "</drake:proximity_properties>")


def _sdf_geometry(kind: str, g: Geometry) -> str:
    body = [f"    <{kind} name={quoteattr(g.name)}><pose>{_fmt(g.xyz)} {_fmt(g.rpy)}</pose>",
            f"      <geometry>{_shape_sdf(g.shape)}</geometry>"]
    if kind == "visual":
        body.append(f"      <material><diffuse>{_fmt(g.color)}</diffuse></material>")
    elif g.contact is not None:
        body.append("      " + _proximity(g.contact))
    body.append(f"    </{kind}>")
    return "\n".join(body)


def _urdf_geometry(kind: str, g: Geometry) -> str:
    body = [f"    <{kind} name={quoteattr(g.name)}><origin xyz=\"{_fmt(g.xyz)}\" rpy=\"{_fmt(g.rpy)}\"/>",
            f"      <geometry>{_shape_urdf(g.shape)}</geometry>"]
    if kind == "visual":
        body.append(f'      <material><color rgba="{_fmt(g.color)}"/></material>')
    elif g.contact is not None:
        body.append("      " + _proximity(g.contact, urdf=True))
    body.append(f"    </{kind}>")
    return "\n".join(body)


def _sdf_inertial(i: Inertial) -> str:
    ixx, iyy, izz = i.inertia
    return (f"    <inertial><pose>{_fmt(i.com)} 0 0 0</pose><mass>{i.mass:.9g}</mass>"
            f"<inertia><ixx>{ixx:.9g}</ixx><iyy>{iyy:.9g}</iyy><izz>{izz:.9g}</izz>"
            "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>")


def _urdf_inertial(i: Inertial) -> str:
    ixx, iyy, izz = i.inertia
    return (f'    <inertial><origin xyz="{_fmt(i.com)}" rpy="0 0 0"/><mass value="{i.mass:.9g}"/>'
            f'<inertia ixx="{ixx:.9g}" iyy="{iyy:.9g}" izz="{izz:.9g}" ixy="0" ixz="0" iyz="0"/></inertial>')


def _sdf_joint(j: Joint) -> str:
    kind = "revolute" if j.type == "continuous" else j.type
    lines = [f"  <joint name={quoteattr(j.name)} type={quoteattr(kind)}>",
             f"    <parent>{j.parent}</parent><child>{j.child}</child>",
             f"    <pose relative_to={quoteattr(j.parent)}>{_fmt(j.xyz)} {_fmt(j.rpy)}</pose>"]
    if j.type != "fixed":
        lower = j.lower if j.lower is not None else -math.inf
        upper = j.upper if j.upper is not None else math.inf
        limit = f"<lower>{lower:.12g}</lower><upper>{upper:.12g}</upper><effort>{j.effort:.9g}</effort>"
        if j.velocity is not None:
            limit += f"<velocity>{j.velocity:.9g}</velocity>"
        dyn = f"<damping>{j.damping:.9g}</damping>"
        if j.spring_stiffness > 0:
            dyn += f"<spring_stiffness>{j.spring_stiffness:.9g}</spring_stiffness><spring_reference>0</spring_reference>"
        lines.append(f"    <axis><xyz>{_fmt(j.axis)}</xyz><limit>{limit}</limit><dynamics>{dyn}</dynamics></axis>")
        if j.effort > 0:
            lines.append(f"    <drake:rotor_inertia>{j.rotor_inertia:.9g}</drake:rotor_inertia>"
                         f"<drake:gear_ratio>{j.gear_ratio:.9g}</drake:gear_ratio>")
        if j.mimic is not None:
            other, mult, off = j.mimic
            lines.append(f'    <drake:mimic joint={quoteattr(other)} multiplier="{mult:.9g}" offset="{off:.9g}"/>')
    lines.append("  </joint>")
    return "\n".join(lines)


def _urdf_joint(j: Joint) -> str:
    kind = j.type
    if kind == "revolute" and j.lower is None:
        kind = "continuous"
    lines = [f"  <joint name={quoteattr(j.name)} type={quoteattr(kind)}>",
             f'    <parent link={quoteattr(j.parent)}/><child link={quoteattr(j.child)}/>',
             f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>']
    if kind != "fixed":
        lines.append(f'    <axis xyz="{_fmt(j.axis)}"/>')
        attrs = f'effort="{j.effort:.9g}" velocity="{(j.velocity or 0.0):.9g}"'
        if kind != "continuous":
            attrs = f'lower="{j.lower:.12g}" upper="{j.upper:.12g}" ' + attrs
        lines.append(f"    <limit {attrs}/>")
        lines.append(f'    <dynamics damping="{j.damping:.9g}"/>')
        if j.mimic is not None:
            other, mult, off = j.mimic
            lines.append(f'    <mimic joint={quoteattr(other)} multiplier="{mult:.9g}" offset="{off:.9g}"/>')
        if j.spring_stiffness > 0:
            lines.append(f"    <!-- series elastic spring: stiffness {j.spring_stiffness:.6g} N m/rad "
                         "(URDF has no joint-spring element; the SDFormat export carries it) -->")
    lines.append("  </joint>")
    return "\n".join(lines)


def _filter_group(links: list[Link], urdf: bool = False) -> str:
    """No collisions within the robot; URDF names members and groups in attributes, SDFormat in text."""
    if urdf:
        members = "".join(f"<drake:member link={quoteattr(link.name)}/>" for link in links)
        ignored = '<drake:ignored_collision_filter_group name="self"/>'
    else:
        members = "".join(f"<drake:member>{link.name}</drake:member>" for link in links)
        ignored = "<drake:ignored_collision_filter_group>self</drake:ignored_collision_filter_group>"
    return f'  <drake:collision_filter_group name="self">{members}{ignored}</drake:collision_filter_group>'


