"""The figures docs/identification.md quotes for the whole arm's reference-log fit:
`PYTHONPATH=. python -m tests.arm_reference_figures` fits every joint's friction and the
inertia scale to the 4 s log of `tests.arm_reference_sim` (friction through the whole
mass matrix), then to a run of kp 0.7 times the gains the fit is told (forced, to show
what the refused fit would be), and prints each value against the truth and each
joint's checks."""

from __future__ import annotations

import time

from gaintune.ident.arm.output_error import ArmReferenceFit, identify_arm_reference
from gaintune.ident.arm.records import checked_reference_log
from gaintune.sim.scenario import scenario_from_mapping
from tests.arm_reference_sim import (
    COULOMB_NM,
    INERTIA_SCALE,
    VISCOUS_NM_S,
    base_scenario,
    simulate_reference_run,
)


def _fit(kp_scale: float = 1.0) -> tuple[ArmReferenceFit, float]:
    base = scenario_from_mapping(base_scenario())
    run = simulate_reference_run(4.0, kp_scale=kp_scale)
    log = checked_reference_log(
        "simulated", run.joints, run.time_s, run.position_rad, run.reference_rad, step_s=base.step_s
    )
    started = time.perf_counter()
    fit = identify_arm_reference(
        base,
        log,
        ("pid", {}),
        ["coulomb", "viscous", "inertia_scale"],
        force=kp_scale != 1.0,
    )
    return fit, time.perf_counter() - started


def _report(fit: ArmReferenceFit, seconds: float) -> None:
    truth = {"inertia_scale": INERTIA_SCALE}
    for j, joint in enumerate(fit.joints):
        truth[f"coulomb.{joint}"] = float(COULOMB_NM[j])
        truth[f"viscous.{joint}"] = float(VISCOUS_NM_S[j])
    print(
        f"  {fit.evaluations} plants in {fit.runs} arm-mode runs, {seconds:.1f} s; RMS "
        f"residual {fit.rms_residual_rad:.3g} rad, Newey-West bandwidth {fit.bandwidth}"
    )
    worst = 0.0
    for name, v in fit.fitted.items():
        error = v.value / truth[name] - 1.0
        worst = max(worst, abs(error))
        inside = v.ci95_low <= truth[name] <= v.ci95_high
        print(
            f"  {name:28s} {v.value:9.4f} [{v.ci95_low:.4f}, {v.ci95_high:.4f}]  truth "
            f"{truth[name]:.4f}  {error:+.2%}  {'inside' if inside else 'outside'}"
        )
    print(f"  largest error {worst:.2%}")
    for joint, assessed in fit.assessments.items():
        r_squared, whiteness, validation = assessed.checks
        print(
            f"  {joint:22s} whiteness {whiteness.figure:.1%}, validation "
            f"{validation.figure:.3g}, R^2 {r_squared.figure:.4f}"
        )
    print(f"  checks failed: {len(fit.forced)}")


def main() -> None:
    for kp_scale, what in [(1.0, "the gains given"), (0.7, "kp 0.7 times the gains given")]:
        print(f"{what}:")
        _report(*_fit(kp_scale))


if __name__ == "__main__":
    main()
