"""A planar two-link arm rotating about y, with masses and lengths that the hand-computed
D(q) and G(q) of the tests use."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TwoLink:
    m1_kg: float = 2.0
    m2_kg: float = 1.0
    l1_m: float = 0.5  # shoulder to elbow
    c1_m: float = 0.25  # shoulder to the upper link's centre of mass
    c2_m: float = 0.2  # elbow to the forearm's centre of mass
    i1_kgm2: float = 0.02  # about y, at the centre of mass
    i2_kgm2: float = 0.006
    effort_nm: tuple[float, float] = (40.0, 20.0)
    velocity_rad_s: tuple[float, float] = (3.0, 4.0)
    lower_rad: tuple[float, float] = (-3.0, -2.5)
    upper_rad: tuple[float, float] = (3.0, 2.5)
    shoulder_friction_nm: float = 1.2
    shoulder_damping_nm_s: float = 0.5

    def urdf(self, mass_override: str | None = None) -> str:
        m1 = mass_override if mass_override is not None else repr(self.m1_kg)
        return f"""<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="upper">
    <inertial>
      <origin xyz="{self.c1_m} 0 0"/>
      <mass value="{m1}"/>
      <inertia ixx="0.01" iyy="{self.i1_kgm2}" izz="0.03" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="fore">
    <inertial>
      <origin xyz="{self.c2_m} 0 0"/>
      <mass value="{self.m2_kg}"/>
      <inertia ixx="0.005" iyy="{self.i2_kgm2}" izz="0.007" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit effort="{self.effort_nm[0]}" velocity="{self.velocity_rad_s[0]}"
           lower="{self.lower_rad[0]}" upper="{self.upper_rad[0]}"/>
    <dynamics damping="{self.shoulder_damping_nm_s}" friction="{self.shoulder_friction_nm}"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="{self.l1_m} 0 0"/><axis xyz="0 1 0"/>
    <limit effort="{self.effort_nm[1]}" velocity="{self.velocity_rad_s[1]}"
           lower="{self.lower_rad[1]}" upper="{self.upper_rad[1]}"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="fore"/><child link="tool0"/><origin xyz="0.4 0 0"/>
  </joint>
</robot>
"""

    def write(self, folder: Path, name: str = "two_link.urdf") -> Path:
        path = folder / name
        path.write_text(self.urdf())
        return path

    # Rotation about y by q maps x to (cos q, 0, -sin q): the centres of mass sit at
    # heights z1 = -c1 sin q1 and z2 = -l1 sin q1 - c2 sin(q1 + q2), and V = g (m1 z1 +
    # m2 z2) with g = 9.81 downwards along -z.

    def mass_matrix(self, q1: float, q2: float) -> list[list[float]]:
        import math

        m1, m2, l1, c1, c2 = self.m1_kg, self.m2_kg, self.l1_m, self.c1_m, self.c2_m
        d22 = self.i2_kgm2 + m2 * c2**2
        d12 = d22 + m2 * l1 * c2 * math.cos(q2)
        d11 = self.i1_kgm2 + m1 * c1**2 + d22 + m2 * (l1**2 + 2 * l1 * c2 * math.cos(q2))
        return [[d11, d12], [d12, d22]]

    def gravity(self, q1: float, q2: float, g: float = 9.81) -> list[float]:
        import math

        m1, m2, l1, c1, c2 = self.m1_kg, self.m2_kg, self.l1_m, self.c1_m, self.c2_m
        g2 = -g * m2 * c2 * math.cos(q1 + q2)
        g1 = -g * (m1 * c1 * math.cos(q1) + m2 * l1 * math.cos(q1)) + g2
        return [g1, g2]
