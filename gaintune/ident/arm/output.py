"""What a whole-arm fit writes: the calibrated URDF and the fit's report.

The URDF is the user's file with the inertials of the moving links replaced by the
consistent bodies (read with defusedxml, no DTD or entities; written with ElementTree,
so comments are not kept). pinocchio merges links attached by fixed joints into the
moving body they hang from, and identifies the merged body: its inertial goes to the link
the moving joint carries, and the fixed-attached links lose theirs (their mass is in it).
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


def calibrated_urdf(data: bytes, model: pin.Model, source: str = "urdf") -> bytes:
    """The URDF with each moving link's inertial from `model` (the calibrated arm)."""
    root = parsed_urdf(data, source)
    links = {str(link.get("name")): link for link in root.findall("link")}
    joints = {str(joint.get("name")): joint for joint in root.findall("joint")}
    for j in range(1, model.njoints):
        child = joints[model.names[j]].find("child")
        assert child is not None  # checked by parsed_urdf
        name = str(child.get("link"))
        _set_inertial(links[name], model.inertias[j])
        for fixed in _fixed_descendants(root, name):
            for old in links[fixed].findall("inertial"):
                links[fixed].remove(old)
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


def write_outputs(
    fit: ArmFit, urdf: bytes, standard_names: list[str], out_dir: Path, source: str
) -> list[Path]:
    """calibrated.urdf and arm_fit.json in `out_dir`; the paths written."""
    import json

    out_dir.mkdir(parents=True, exist_ok=True)
    urdf_path, report_path = out_dir / URDF_NAME, out_dir / REPORT_NAME
    urdf_path.write_bytes(calibrated_urdf(urdf, fit.model, source))
    report_path.write_text(json.dumps(fit_report(fit, standard_names), indent=2) + "\n")
    return [urdf_path, report_path]
