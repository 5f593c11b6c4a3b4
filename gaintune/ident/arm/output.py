"""What a whole-arm fit writes: the calibrated URDF, an arm-mode scenario on it and the
fit's report.

The URDF is the user's file with the inertials of the moving links replaced by the
consistent bodies (read with defusedxml, no DTD or entities; written with ElementTree,
so comments are not kept). pinocchio merges links attached by fixed joints into the
moving body they hang from, and identifies the merged body: its inertial goes to the link
the moving joint carries, and the fixed-attached links lose theirs (their mass is in it).
Each moving joint's `<dynamics>` gets the fitted friction, `friction` the Coulomb (Nm)
and `damping` the viscous (Nm s/rad), which is where a scenario on a URDF takes its
joints' friction from when it sets none (`sim.robot.default_friction`): the scenario
written beside it (`SCENARIO_NAME`, mode arm, all joints) therefore simulates each joint
with its own fitted friction. A negative fitted value (no physical joint has one) is
written as 0; the offset has no place in a URDF or a scenario and stays in the report.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement, tostring

import numpy as np
import pinocchio as pin

from gaintune.ident.arm.identify import ArmFit
from gaintune.sim.urdf import parsed_urdf

URDF_NAME = "calibrated.urdf"
SCENARIO_NAME = "calibrated_arm.yaml"
REPORT_NAME = "arm_fit.json"


def _fixed_descendants(root: Element, link: str) -> list[str]:
    """The links hanging from `link` by fixed joints, at any depth."""
    found, frontier = [], [link]
    while frontier:
        parent = frontier.pop()
        for joint in root.findall("joint"):
            parent_element, child_element = joint.find("parent"), joint.find("child")
            if joint.get("type") != "fixed" or parent_element is None or child_element is None:
                continue
            if parent_element.get("link") == parent:
                child = str(child_element.get("link"))
                found.append(child)
                frontier.append(child)
    return found


def _set_inertial(link: Element, inertia: pin.Inertia) -> None:
    """The link's <inertial>: the centre of mass, the mass and the inertia about it."""
    for old in link.findall("inertial"):
        link.remove(old)
    inertial = SubElement(link, "inertial")
    c = inertia.lever
    SubElement(inertial, "origin", xyz=f"{c[0]:.17g} {c[1]:.17g} {c[2]:.17g}", rpy="0 0 0")
    SubElement(inertial, "mass", value=f"{inertia.mass:.17g}")
    i = inertia.inertia
    values = {
        "ixx": i[0, 0],
        "ixy": i[0, 1],
        "ixz": i[0, 2],
        "iyy": i[1, 1],
        "iyz": i[1, 2],
        "izz": i[2, 2],
    }
    SubElement(inertial, "inertia", {k: f"{v:.17g}" for k, v in values.items()})


def _set_friction(joint: Element, coulomb_nm: float, viscous_nm_s: float) -> None:
    """The joint's <dynamics friction damping>, other attributes of it kept."""
    dynamics = joint.find("dynamics")
    if dynamics is None:
        dynamics = SubElement(joint, "dynamics")
    dynamics.set("friction", f"{max(coulomb_nm, 0.0):.17g}")
    dynamics.set("damping", f"{max(viscous_nm_s, 0.0):.17g}")


def _set_inertials(
    root: Element, links: dict[str, Element], joints: dict[str, Element], model: pin.Model
) -> None:
    """Each moving link's <inertial> from the model's body; the links hung from it by
    fixed joints lose theirs (pinocchio merged them into that body)."""
    for j in range(1, model.njoints):
        child = joints[model.names[j]].find("child")
        assert child is not None  # checked by parsed_urdf
        name = str(child.get("link"))
        _set_inertial(links[name], model.inertias[j])
        for fixed in _fixed_descendants(root, name):
            for old in links[fixed].findall("inertial"):
                links[fixed].remove(old)


def calibrated_urdf(
    data: bytes,
    model: pin.Model | None,
    source: str = "urdf",
    friction: dict[str, tuple[float, float]] | None = None,
) -> bytes:
    """The URDF with each moving link's inertial from `model` (the calibrated arm; None:
    the inertials kept, as a reference log's fit leaves them) and, given, each joint's
    (coulomb Nm, viscous Nm s/rad) friction in its <dynamics>."""
    root = parsed_urdf(data, source)
    links = {str(link.get("name")): link for link in root.findall("link")}
    joints = {str(joint.get("name")): joint for joint in root.findall("joint")}
    if model is not None:
        _set_inertials(root, links, joints, model)
    for name, (coulomb, viscous) in (friction or {}).items():
        _set_friction(joints[name], coulomb, viscous)
    return b'<?xml version="1.0"?>\n' + tostring(root, encoding="utf-8", xml_declaration=False)


def _value(v: Any) -> dict[str, float]:
    return {"value": v.value, "ci95_low": v.ci95_low, "ci95_high": v.ci95_high}


def _combination(row: np.ndarray, names: list[str]) -> dict[str, float]:
    return {names[i]: float(row[i]) for i in np.flatnonzero(row)}


def fit_report(fit: ArmFit, standard_names: list[str]) -> dict[str, Any]:
    """The fit as a JSON-ready dict: base parameters (their definition as combinations of
    the standard ones, least squares with 95 % intervals, the consistent bodies' value),
    friction per joint, the held-out validation and the checks."""
    base = [
        {
            "name": name,
            **_value(fitted),
            "consistent": float(fit.base_consistent[i]),
            "combination": _combination(fit.projection.matrix[i], standard_names),
        }
        for i, (name, fitted) in enumerate(fit.base_ls.items())
    ]
    return {
        "joints": list(fit.joints),
        "base_parameters": base,
        "friction": {
            joint: {kind: {**_value(v), "unit": v.unit} for kind, v in values.items()}
            for joint, values in fit.friction.items()
        },
        "validation": {
            joint: {
                "rms_error_nm": v.rms_error_nm,
                "noise_floor_nm": v.noise_floor_nm,
                "ratio": v.ratio,
            }
            for joint, v in fit.validation.items()
        },
        "checks": {
            "condition_number": fit.condition_number,
            "min_mass_matrix_eigenvalue": fit.min_mass_eigenvalue,
            "consistent_fit_converged": fit.consistency.success,
            "consistent_fit_message": fit.consistency.message,
            "consistent_cost_increase_nm2": fit.consistency.cost_increase,
            "rms_residual_nm": fit.rms_residual_nm,
            "newey_west_bandwidth": fit.bandwidth,
        },
        "samples": {"fitted": fit.samples_fitted, "validated": fit.samples_validated},
    }


def fitted_friction(fit: ArmFit) -> dict[str, tuple[float, float]]:
    """joint -> (coulomb Nm, viscous Nm s/rad) of the consistent fit."""
    return {
        joint: (values["coulomb"].value, values["viscous"].value)
        for joint, values in fit.friction.items()
    }


def arm_scenario(fit: ArmFit) -> dict[str, Any]:
    """An arm-mode scenario on the calibrated URDF beside it: every joint moves, its
    friction the URDF's (the fitted one), the other fields the defaults."""
    return {
        "name": "calibrated_arm",
        "robot": {"urdf": URDF_NAME},
        "mode": "arm",
        "joint": fit.joints[0],
    }


SCENARIO_HEADER = """\
# gaintune identify --arm: an arm-mode scenario on calibrated.urdf (beside this file),
# whose inertials and joint <dynamics friction damping> are the fitted ones; friction
# is not set here, so each joint takes its own from the URDF. Add a reference (or
# references per joint), gains and the rest as for any scenario.
"""


def write_outputs(
    fit: ArmFit, urdf: bytes, standard_names: list[str], out_dir: Path, source: str
) -> list[Path]:
    """calibrated.urdf, calibrated_arm.yaml and arm_fit.json in `out_dir`; the paths
    written."""
    import json

    import yaml

    out_dir.mkdir(parents=True, exist_ok=True)
    urdf_path, report_path = out_dir / URDF_NAME, out_dir / REPORT_NAME
    scenario_path = out_dir / SCENARIO_NAME
    urdf_path.write_bytes(calibrated_urdf(urdf, fit.model, source, fitted_friction(fit)))
    scenario_path.write_text(SCENARIO_HEADER + yaml.safe_dump(arm_scenario(fit), sort_keys=False))
    report_path.write_text(json.dumps(fit_report(fit, standard_names), indent=2) + "\n")
    return [urdf_path, scenario_path, report_path]
