"""The unit-box mapping of search spaces."""

from __future__ import annotations

import numpy as np
import pytest

from gaintune.sim.controllers import GainError, get_controller
from gaintune.tuner.space import GainOverride, search_space


def test_unit_box_maps_onto_declared_bounds_and_back() -> None:
    space = search_space(get_controller("pid"))
    assert space.names == ["kp", "ki", "kd"]  # fixed-by-default gains are not tuned
    unit = np.random.default_rng(0).uniform(0, 1, (50, space.dims))
    gains = space.to_gains(unit)
    np.testing.assert_allclose(space.to_unit(gains), unit, rtol=1e-12, atol=1e-12)
    corners = space.to_gains(np.array([[0.0] * 3, [1.0] * 3, [0.5] * 3]))
    kp = get_controller("pid").gain("kp")
    assert corners[0, 0] == pytest.approx(kp.low)
    assert corners[1, 0] == pytest.approx(kp.high)
    assert corners[2, 0] == pytest.approx(np.sqrt(kp.low * kp.high))  # log scale: geometric
    # untuned gains keep their defaults
    np.testing.assert_array_equal(
        corners[:, 3], get_controller("pid").gain("derivative_filter_s").default
    )


@pytest.mark.parametrize("controller", ["pid", "smc", "ladrc", "dosmc", "ros2_pid"])
def test_the_corners_of_the_box_are_gains_the_controller_accepts(controller: str) -> None:
    """exp(log(high)) can be a rounding above `high` (1e5 gives 100000.00000000001): the
    gp optimiser proposed that corner, and the run stopped on "outside its bounds"."""
    spec = get_controller(controller)
    space = search_space(spec)
    corners = space.to_gains(np.array([[0.0] * space.dims, [1.0] * space.dims]))
    spec.check_bounds(corners)  # the simulator's own check, exact: raises GainError
    for dimension in space.dimensions:
        gain = dimension.gain
        assert corners[0, dimension.column] == pytest.approx(gain.low, rel=1e-12)
        assert corners[1, dimension.column] == pytest.approx(gain.high, rel=1e-12)


def test_overrides_fix_narrow_and_add_gains() -> None:
    space = search_space(
        get_controller("ladrc"),
        {
            "wo": GainOverride(fixed=800.0 / 3.0),
            "wc": GainOverride(low=10.0, high=20.0, scale="linear"),
        },
    )
    assert space.names == ["wc", "b0_scale"]
    gains = space.to_gains(np.array([[0.5, 0.5]]))
    assert gains[0, 0] == pytest.approx(15.0)
    assert gains[0, 1] == pytest.approx(800.0 / 3.0)
    pid = search_space(get_controller("pid"), {"derivative_filter_s": GainOverride(tune=True)})
    assert "derivative_filter_s" in pid.names


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"kq": GainOverride(fixed=1.0)}, "unknown gain"),
        ({"kp": GainOverride(fixed=-1.0)}, "outside the gain's bounds"),
        ({"kp": GainOverride(low=10.0, high=1e9)}, "kp.high: 1e\\+09 is outside"),
        (
            {
                "kp": GainOverride(fixed=1.0),
                "ki": GainOverride(fixed=1.0),
                "kd": GainOverride(fixed=1.0),
            },
            "nothing to tune",
        ),
    ],
)
def test_bad_overrides_name_the_gain(override: dict[str, GainOverride], message: str) -> None:
    with pytest.raises(GainError, match=message):
        search_space(get_controller("pid"), override)


def test_low_above_high_is_refused() -> None:
    with pytest.raises(ValueError, match="low"):
        GainOverride(low=5.0, high=1.0)
