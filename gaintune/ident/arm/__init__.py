"""Whole-arm identification from a torque log of every joint at once: the base inertial
parameters and each joint's friction, kept physically consistent, with intervals and a
held-out validation (`identify_arm`), and the calibrated URDF they make."""

from gaintune.ident.arm.identify import ArmFit, identify_arm

__all__ = ["ArmFit", "identify_arm"]
