"""Paper section 4.2, Fig. 6: the GPIO loop with PD feedback across SNR levels; the lowest
SNR from which every higher one is stable (no divergence, max error below the study's
`stability_bound_deg`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gaintune.report.case import Context, Figure, Sweep, fmt
from gaintune.report.sweep import SweepPoint, sweep_entry, sweep_points

PAPER_MIN_STABLE_SNR_DB = 40.0


@dataclass(frozen=True)
class NoiseSummary:
    controllers: list[str]
    points: list[SweepPoint]
    bound_deg: float

    def json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for controller in self.controllers:
            entry = sweep_entry(controller, self.points)
            stable = [
                ok and e is not None and e < self.bound_deg
                for ok, e in zip(entry["success"], entry["max_steady_error_deg"], strict=True)
            ]
            entry["stable"] = stable
            entry["min_stable_snr_db"] = lowest_stable(entry["values"], stable)
            entry["paper_min_stable_snr_db"] = PAPER_MIN_STABLE_SNR_DB
            entry["stability_bound_deg"] = self.bound_deg
            out[controller] = entry
        out["min_stable_snr_db"] = min(
            (e["min_stable_snr_db"] for e in out.values() if e["min_stable_snr_db"] is not None),
            default=None,
        )
        return out

    def entries(self) -> dict[str, dict[str, Any]]:
        return {c: e for c, e in self.json().items() if isinstance(e, dict)}

    def markdown(self) -> list[str]:
        lines = ["## Measurement noise, GPIO + PD (Fig. 6)", ""]
        for controller, entry in self.entries().items():
            per = ", ".join(
                f"{v:g} dB: {fmt(e)}{'' if ok else ' (unstable)'}"
                for v, e, ok in zip(
                    entry["values"], entry["max_steady_error_deg"], entry["stable"], strict=True
                )
            )
            lines.append(
                f"- {controller}: lowest stable SNR {fmt(entry['min_stable_snr_db'])} "
                f"dB (paper: {entry['paper_min_stable_snr_db']:g} dB; stable = no "
                f"divergence and max error below {entry['stability_bound_deg']:g} "
                f"deg). {per}"
            )
        return [*lines, ""]

    def figures(self) -> list[Figure]:
        entries = self.entries()
        return [
            Sweep(
                "noise",
                [p.value for p in self.points],
                {f"{c} (GPIO + PD)": e["max_steady_error_deg"] for c, e in entries.items()},
                "position SNR (dB)",
                "GPIO loop with PD feedback under noise",
                bound=self.bound_deg,
            )
        ]


def lowest_stable(values: list[float], stable: list[bool]) -> float | None:
    """The lowest value from which every higher value is stable too."""
    lowest = None
    for value, ok in sorted(zip(values, stable, strict=True), reverse=True):
        if not ok:
            break
        lowest = value
    return lowest


def evaluate(ctx: Context) -> NoiseSummary:
    return NoiseSummary(
        list(ctx.study.spec.controllers), sweep_points(ctx), ctx.study.spec.stability_bound_deg
    )
