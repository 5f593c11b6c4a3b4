"""The joint plant against pinocchio's own algorithms and an independent ODE integration."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete, lsim

from gaintune.sim import actuators, robot
from gaintune.sim.controllers import ControllerSpec, Gain
from gaintune.sim.controllers._base import Nominal, Sensed
from gaintune.sim.kernel import interpolate_periodic
from gaintune.sim.lanes import Layout
from gaintune.sim.plant import joint_plant_of
from gaintune.sim.runner import simulate
from gaintune.sim.scenario import Scenario

HOME = np.array([0.3, -1.2, 0.4, -0.8, 1.1, 0.2])


@pytest.fixture(scope="module")
def ur5() -> pin.Model:
    return robot.load_model("ur5")[0]


def test_unknown_robot_names_the_valid_ones() -> None:
    with pytest.raises(robot.RobotError, match="valid robots: .*ur5"):
        robot.load_model("ur55")


def test_unknown_joint_names_the_valid_ones(ur5: pin.Model) -> None:
    with pytest.raises(robot.RobotError, match="valid joints: .*elbow_joint"):
        robot.joint_id(ur5, "knee")


@pytest.mark.parametrize("joint", ["shoulder_lift_joint", "elbow_joint", "wrist_1_joint"])
def test_inertia_and_gravity_agree_with_pinocchio(ur5: pin.Model, joint: str) -> None:
    jid = robot.joint_id(ur5, joint)
    dyn = robot.joint_dynamics(ur5, jid, HOME)
    data = ur5.createData()
    rng = np.random.default_rng(1)
    for angle in rng.uniform(-4.0, 4.0, 20):
        q = HOME.copy()
        q[jid - 1] = angle
        # D_jj does not depend on the joint's own angle for a serial arm
        assert dyn.inertia_kgm2 == pytest.approx(
            pin.crba(ur5, data, q)[jid - 1, jid - 1], rel=1e-12
        )
        g = pin.computeGeneralizedGravity(ur5, data, q)[jid - 1]
        assert dyn.gravity(angle) == pytest.approx(g, abs=2e-5 * max(1.0, abs(g)))


def test_payload_is_a_point_mass_at_the_tool(ur5: pin.Model) -> None:
    """D_jj grows by m |J_v|^2 and G_j by m g J_v,z, J_v the tool point's Jacobian column."""
    jid = robot.joint_id(ur5, "elbow_joint")
    loaded = robot.with_payload(ur5, 2.0, "tool0")
    data = ur5.createData()
    jacobian = pin.computeFrameJacobian(
        ur5, data, HOME, ur5.getFrameId("tool0"), pin.LOCAL_WORLD_ALIGNED
    )
    j_v = jacobian[:3, jid - 1]
    d0 = robot.joint_dynamics(ur5, jid, HOME).inertia_kgm2
    d1 = robot.joint_dynamics(loaded, jid, HOME).inertia_kgm2
    assert d1 - d0 == pytest.approx(2.0 * j_v @ j_v, rel=1e-9)
    g0 = pin.computeGeneralizedGravity(ur5, ur5.createData(), HOME)[jid - 1]
    g1 = pin.computeGeneralizedGravity(loaded, loaded.createData(), HOME)[jid - 1]
    assert g1 - g0 == pytest.approx(2.0 * 9.81 * j_v[2], rel=1e-3)


# An open-loop "controller": tau = A sin(w t) + offset, to drive the plant alone.
OPEN_PARAMS = Layout("open loop params", ["amplitude", "omega", "offset"])
OPEN = OPEN_PARAMS.at


@nb.njit(inline="always")
def open_loop_init(p: np.ndarray, s: np.ndarray, w: np.ndarray, c: int, b: int, y0: float) -> None:
    pass


@nb.njit(inline="always")
def open_loop_step(
    p: np.ndarray,
    s: np.ndarray,
    w: np.ndarray,
    c: int,
    b: int,
    shared: tuple[bool],
    shared_by_lanes: bool,
    t: float,
    h: float,
    x: Sensed,
    m: Nominal,
) -> float:
    tau = p[c, OPEN.amplitude + b] * math.sin(p[c, OPEN.omega + b] * t) + p[c, OPEN.offset + b]
    return min(m.tau_max_nm, max(-m.tau_max_nm, tau))


OPEN_LOOP = ControllerSpec(
    "open_loop",
    "open loop",
    (
        Gain("amplitude", -1e3, 1e3, 0.0, "Nm"),
        Gain("omega", 0.0, 1e3, 0.0, "rad/s"),
        Gain("offset", -1e3, 1e3, 0.0, "Nm"),
    ),
    OPEN_PARAMS,
    Layout("open loop state", []),
    prepare=lambda gains, step_s: dict(gains),
    init=open_loop_init,
    step=open_loop_step,
    uses_observer_velocity=False,
)


def run_open_loop(scenario: Scenario, amplitude: float, omega: float, offset: float) -> np.ndarray:
    gains = {"amplitude": amplitude, "omega": omega, "offset": offset}
    result = simulate(scenario, OPEN_LOOP, gains, record=True)
    return np.asarray(result.position_rad[0], dtype=float)


@pytest.mark.parametrize("delay_steps", [0, 3])
def test_joint_plant_matches_solve_ivp_with_pinocchio_gravity(
    ur5: pin.Model, delay_steps: int
) -> None:
    sc = Scenario(
        home=HOME.tolist(),
        duration_s=1.5,
        actuator="ideal",
        noise=None,
        control_delay_steps=delay_steps,
        reference={"kind": "step", "amplitude_rad": 0.0},
        friction={"coulomb_nm": 0.0, "viscous_nm_s": 2.0},
    )
    amplitude, omega, offset = 12.0, 2 * np.pi * 1.3, -8.0
    q = run_open_loop(sc, amplitude, omega, offset)
    jid = robot.joint_id(ur5, "elbow_joint")
    inertia = robot.joint_dynamics(ur5, jid, HOME).inertia_kgm2
    data = ur5.createData()
    h = sc.step_s

    def rhs(t: float, x: np.ndarray) -> list[float]:
        config = HOME.copy()
        config[jid - 1] = x[0]
        k = np.floor(t / h + 1e-9) - delay_steps  # the command of delay_steps periods ago
        tau = amplitude * np.sin(omega * k * h) + offset if k >= 0 else 0.0  # held
        gravity = pin.computeGeneralizedGravity(ur5, data, config)[jid - 1]
        return [x[1], (tau - gravity - 2.0 * x[1]) / inertia]

    t = np.arange(q.size) * h
    ref = solve_ivp(
        rhs, (0.0, t[-1]), [HOME[jid - 1], 0.0], t_eval=t, max_step=h / 4, rtol=1e-10, atol=1e-12
    )
    assert np.ptp(ref.y[0]) > 0.3  # the joint really moved
    # one physics step per period: the step is exact for the held torque and reads gravity at
    # its midpoint (semi-implicit Euler needed 20 sub-steps for 2e-3 rad)
    assert np.max(np.abs(q - ref.y[0])) < 1e-5


def test_coulomb_friction_holds_a_joint_at_rest_without_creep_or_chatter() -> None:
    sc = Scenario(
        home=HOME.tolist(),
        duration_s=2.0,
        actuator="ideal",
        noise=None,
        reference={"kind": "step", "amplitude_rad": 0.0},
    )
    coulomb = float(joint_plant_of(sc).inputs.coulomb_nm[0])
    gravity = float(
        robot.cached_joint_dynamics("ur5", "elbow_joint", tuple(HOME), 0.0, "").gravity(HOME[2])
    )
    below = 0.8 * coulomb
    q = run_open_loop(sc, 0.0, 0.0, gravity + below)
    assert np.all(q == HOME[2])  # exactly at rest: no creep, no chatter
    q_moving = run_open_loop(sc, 0.0, 0.0, gravity + 1.5 * coulomb)
    assert q_moving[-1] - HOME[2] > 1e-3  # above breakaway it does move


def test_two_mass_actuator_dc_gain_boundedness_and_step_average() -> None:
    h = 1e-3
    coeff = actuators.two_mass(h)
    x = np.zeros(2)
    outputs = []
    for _ in range(10_000):  # 10 s of a unit step
        outputs.append(coeff.C @ x + coeff.D)
        x = coeff.A @ x + coeff.B
    outputs_arr = np.array(outputs)
    assert np.all(np.isfinite(outputs_arr)) and np.max(np.abs(outputs_arr)) < 2.0
    assert outputs_arr[-2000:].mean() == pytest.approx(3.13 / (3.13 + 1.88), rel=1e-3)
    # the step average equals the mean of the continuous output over the first step
    A, B, C = actuators.two_mass_state_space()
    fine = np.linspace(0.0, h, 200_001)
    _, y, _ = lsim((A, B[:, None], C[None, :], np.zeros((1, 1))), np.ones_like(fine), fine)
    assert coeff.D == pytest.approx(np.trapezoid(y, fine) / h, rel=1e-4)
    # and the time-weighted average, what the link's angle integrates: 2/h^2 int (h - s) y
    weighted = 2.0 / h**2 * np.trapezoid((h - fine) * y, fine)
    assert coeff.D_q == pytest.approx(weighted, rel=1e-4)
    assert abs(coeff.D_q - coeff.D) > 1e-3  # a unit command step's ripple: 2e-3 of it
    # and the state update is scipy's exact ZOH discretisation
    Ad, Bd, *_ = cont2discrete((A, B[:, None], C[None, :], np.zeros((1, 1))), h, method="zoh")
    np.testing.assert_allclose(coeff.A, Ad, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(coeff.B, Bd[:, 0], rtol=1e-8)


def test_periodic_gravity_interpolation_wraps_every_angle_to_the_exact_table_entries() -> None:
    """The oracle: the index from exact integer arithmetic (Python's `%`) and the same
    linear weights. Angles on the grid (i0 a multiple of the table's length, where the
    kernel's reciprocal may floor one lower) and far outside one period included."""
    rng = np.random.default_rng(4)
    points, start, step = 360, -np.pi, 2.0 * np.pi / 360
    table = rng.normal(size=2 * points)
    grid = start + step * np.arange(-5 * points, 6 * points, dtype=float)
    angles = np.concatenate([grid, rng.uniform(-60.0, 60.0, 20_000), [np.nan, np.inf]])
    for base in (0, points):
        for q in angles:
            got = interpolate_periodic(table, np.uint64(base), points, start, step, float(q))
            x = (q - start) / step
            if not np.isfinite(x):
                assert np.isnan(got)  # read from entry 0, not outside the table
                continue
            i0 = math.floor(x)
            i, frac = i0 % points, x - i0
            expected = (1.0 - frac) * table[base + i] + frac * table[base + (i + 1) % points]
            assert got == expected, q


def test_a_payload_s_terms_are_pinocchio_s_for_any_mass() -> None:
    """The point mass's D_jj and G_j come from two tables (none and a unit mass, linear
    in between, `robot.cached_joint_dynamics`); pinocchio's own model with that mass
    attached (crba, computeGeneralizedGravity) gives the same to rounding."""
    home = robot.home_configuration("ur5", [0.0, -1.5708, 0.0, 0.0, 0.0, 0.0])
    key = tuple(float(x) for x in home)
    model, _ = robot.load_model("ur5")
    jid = robot.joint_id(model, "elbow_joint")
    for mass_kg in (0.37, 2.0, 13.5):
        combined = robot.cached_joint_dynamics("ur5", "elbow_joint", key, mass_kg, "tool0")
        direct = robot.joint_dynamics(robot.with_payload(model, mass_kg, "tool0"), jid, home)
        assert combined.inertia_kgm2 == pytest.approx(direct.inertia_kgm2, rel=1e-13)
        np.testing.assert_allclose(combined.gravity_nm, direct.gravity_nm, rtol=1e-12, atol=1e-12)
