"""Table cells shared by report.md and the command line."""

from __future__ import annotations

from typing import Any


def margin(entry: dict[str, Any] | None, pattern: str = "{:.3g}") -> str:
    if entry is None:
        return "-"
    text = pattern.format(entry["value"])
    return f">={text}" if entry["at_limit"] else text


MARGIN_HEADERS = (
    "delay margin",
    "gain low",
    "gain high",
    "b0 low",
    "b0 high",
    "payload (kg)",
    "SNR floor (dB)",
)


def margin_cells(entry: dict[str, Any]) -> list[str]:
    """The cells of one robustness block (`ScenarioRobustness.to_dict`), in
    MARGIN_HEADERS order."""
    delay = entry["delay_margin"]
    if delay["steps"] is None:
        return ["fails nominally"] + ["-"] * (len(MARGIN_HEADERS) - 1)
    at = ">=" if delay["at_limit"] else ""
    return [
        f"{at}{delay['steps']} ({at}{delay['ms']:.3g} ms)",
        margin(entry["gain_margin"]["low"]),
        margin(entry["gain_margin"]["high"]),
        margin(entry["inertia_mismatch"]["low"]),
        margin(entry["inertia_mismatch"]["high"]),
        margin(entry["payload_kg"], "{:.2f}"),
        margin(entry["noise_floor_snr_db"], "{:.1f}"),
    ]
