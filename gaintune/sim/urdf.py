"""A user's URDF, checked before pinocchio sees it.

pinocchio (through urdfdom) reports a broken file as "The XML stream does not contain a
valid URDF model" and accepts some physically impossible ones (a negative mass), so the
file is first read with defusedxml, which refuses document type declarations and with
them entity expansion ("billion laughs") and external entities, and each link and joint
is checked here with a message that names it. Meshes are never read: the dynamics need
only the links' inertias and the joints.
"""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from dataclasses import dataclass
from xml.etree.ElementTree import Element, ParseError

import numpy as np
import pinocchio as pin
from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring

from gaintune.sim.errors import InputError

MAX_URDF_BYTES = 4 * 1024 * 1024  # a 6-axis arm's URDF is 10-30 kB; meshes are separate
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


class UrdfError(InputError):
    """A URDF that cannot be a robot: not XML, hostile XML, or a link or joint that is wrong."""


@dataclass(frozen=True, kw_only=True)
class UrdfSummary:
    """What a checked URDF holds."""

    name: str
    sha256: str
    size_bytes: int
    links: int
    joints: tuple[str, ...]  # the moving single-axis joints, in pinocchio's order
    mass_kg: float


def sha256_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _number(element: Element, attribute: str, where: str) -> float:
    text = element.get(attribute)
    try:
        value = float(text if text is not None else "0")
    except ValueError:
        raise UrdfError(f"{where}: {attribute}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise UrdfError(f"{where}: {attribute}={text!r} is not finite")
    return value


def _check_inertial(link: Element, source: str) -> float:
    """The link's mass after checking it is >= 0 with a positive semi-definite inertia."""
    where = f"{source}: link {link.get('name')!r}"
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0
    mass_element = inertial.find("mass")
    mass = 0.0 if mass_element is None else _number(mass_element, "value", f"{where}: mass")
    if mass < 0.0:
        raise UrdfError(f"{where}: negative mass {mass:g} kg")
    inertia = inertial.find("inertia")
    if inertia is not None:
        names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        xx, xy, xz, yy, yz, zz = (_number(inertia, n, f"{where}: inertia") for n in names)
        matrix = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        if np.linalg.eigvalsh(matrix).min() < -1e-12 * max(1.0, float(np.abs(matrix).max())):
            raise UrdfError(f"{where}: the inertia matrix is not positive semi-definite")
    return mass


def _parse(data: bytes, source: str) -> Element:
    if len(data) > MAX_URDF_BYTES:
        raise UrdfError(
            f"{source}: {len(data)} bytes, above the {MAX_URDF_BYTES // (1024 * 1024)} MiB "
            "limit for a URDF (meshes are not needed)"
        )
    try:
        root = fromstring(data, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as e:
        raise UrdfError(
            f"{source}: refused: the XML declares a DTD or entities ({type(e).__name__})"
        ) from None
    except ParseError as e:
        raise UrdfError(f"{source}: not well-formed XML: {e}") from None
    if root.tag != "robot":
        raise UrdfError(f"{source}: the root element is <{root.tag}>, not <robot>")
    return root


def parsed_urdf(data: bytes, source: str = "urdf") -> Element:
    """The URDF's root element, read as `model_from_urdf` reads it (defusedxml, no DTD,
    no entities) and its tree checked."""
    root = _parse(data, source)
    _check_tree(root, source)
    return root


def _check_tree(root: Element, source: str) -> tuple[int, float]:
    """(links, total mass): every joint joins two declared links, each link has one parent."""
    names = [link.get("name") for link in root.findall("link")]
    if not names:
        raise UrdfError(f"{source}: no <link>")
    # counted once and looked up in a set: `list.count` and `in list` per name made a
    # URDF of 20,000 links a quadratic check of minutes
    duplicates = sorted(str(n) for n, count in Counter(names).items() if count > 1)
    if duplicates:
        raise UrdfError(f"{source}: duplicate link name(s) {', '.join(duplicates)}")
    links = set(names)
    mass = sum(_check_inertial(link, source) for link in root.findall("link"))
    children: set[str] = set()
    for joint in root.findall("joint"):
        name = joint.get("name")
        where = f"{source}: joint {name!r}"
        if joint.get("type") not in JOINT_TYPES:
            raise UrdfError(f"{where}: unknown type {joint.get('type')!r}")
        for end in ("parent", "child"):
            element = joint.find(end)
            link = None if element is None else element.get("link")
            if link not in links:
                raise UrdfError(f"{where}: its {end} link {link!r} is not declared")
        child = str(joint.find("child").get("link"))  # type: ignore[union-attr]
        if child in children:
            raise UrdfError(f"{where}: link {child!r} has a second parent")
        children.add(child)
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise UrdfError(f"{source}: expected one root link, found {len(roots)}")
    return len(links), mass


def model_from_urdf(data: bytes, source: str = "urdf") -> pin.Model:
    """The checked URDF's pinocchio model, fixed base (`sim.robot.load_model` caches it
    per file)."""
    _check_tree(_parse(data, source), source)
    return _pinocchio_model(data, source)


def _pinocchio_model(data: bytes, source: str) -> pin.Model:
    """pinocchio's model of a URDF that passed `_check_tree`."""
    try:
        model = pin.buildModelFromXML(data.decode("utf-8"))
    except (ValueError, RuntimeError, UnicodeDecodeError) as e:
        raise UrdfError(f"{source}: pinocchio cannot build a model: {e}") from None
    if not any(model.joints[j].nv == 1 for j in range(1, model.njoints)):
        raise UrdfError(f"{source}: no moving single-axis joint (revolute or prismatic)")
    return model


def check_urdf(data: bytes, source: str = "urdf") -> UrdfSummary:
    """Check a URDF as `model_from_urdf` does and say what it holds."""
    root = _parse(data, source)
    links, mass = _check_tree(root, source)
    model = _pinocchio_model(data, source)
    joints = tuple(str(model.names[j]) for j in range(1, model.njoints) if model.joints[j].nv == 1)
    return UrdfSummary(
        name=str(root.get("name") or ""),
        sha256=sha256_of(data),
        size_bytes=len(data),
        links=links,
        joints=joints,
        mass_kg=mass,
    )
