"""Batch lanes: the structure-of-arrays layout of the compiled closed loops.

A batch of B samples runs as chunks of `LANES` samples. Inside a chunk every quantity
(a gain, an observer state, the joint angle, a metric accumulator) is one row of LANES
contiguous values, so the loop over a chunk's samples is the innermost loop and LLVM
vectorises it; threads take whole ranges of chunks (`sim.parallel`), and time is the loop around the
lanes. A row lives in a flat per-chunk block at offset `row * LANES`: the compiled code
reads `block[c, offset + b]` with offsets that are compile-time constants, which is what
lets LLVM prove that two rows never overlap. 16 lanes keep about 95 % of the speed of
64 (measured) and pad a 30-particle swarm to 32 lanes, not 64.

A `Layout` declares the rows of one block once, by name; the compiled code reads the
offsets from `layout.at` (a named tuple, folded to constants by numba) and `pack` fills a
block from columns by the same names, so no index is matched by hand.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

LANES = 16


class Layout:
    """Named rows of a per-chunk block; a field may span several consecutive rows."""

    def __init__(self, name: str, fields: Sequence[str | tuple[str, int]], start: int = 0) -> None:
        """Rows from `start` on (a layout may follow another one in the same block)."""
        self.name = name
        self.widths: dict[str, int] = {}
        self.rows: dict[str, int] = {}
        row = start
        for field in fields:
            key, width = (field, 1) if isinstance(field, str) else field
            if key in self.widths or width < 1:
                raise ValueError(f"{name}: field {key!r} repeated or of width < 1")
            self.widths[key], self.rows[key] = width, row
            row += width
        self.size = row - start
        self.end = row  # the first row after this layout
        offsets = namedtuple(  # type: ignore[misc]
            f"{name.title().replace(' ', '')}Offsets", list(self.widths)
        )
        self.at: Any = offsets(*(self.rows[key] * LANES for key in self.widths))

    @property
    def names(self) -> list[str]:
        return list(self.widths)

    def pack(self, columns: Mapping[str, np.ndarray], plan: LanePlan) -> np.ndarray:
        """(n_chunks, size * LANES) from per-sample columns ((B,) or (B, width)) by name."""
        if set(columns) != set(self.widths):
            missing = sorted(set(self.widths) - set(columns))
            extra = sorted(set(columns) - set(self.widths))
            raise ValueError(f"{self.name}: missing {missing}, unexpected {extra}")
        block = np.zeros((plan.n_chunks, self.end, LANES))
        for key, width in self.widths.items():
            values = np.asarray(columns[key], dtype=float).reshape(-1, width)[plan.sample]
            rows = values.reshape(plan.n_chunks, LANES, width).transpose(0, 2, 1)
            block[:, self.rows[key] : self.rows[key] + width, :] = rows
        return block.reshape(plan.n_chunks, self.end * LANES)

    def unpack(self, block: np.ndarray, key: str, plan: LanePlan) -> np.ndarray:
        """Field `key` per sample, (B,) or (B, width), read back from a packed block."""
        start, width = self.rows[key], self.widths[key]
        rows = block.reshape(plan.n_chunks, -1, LANES)[:, start : start + width, :]
        per_lane = rows.transpose(0, 2, 1).reshape(plan.n_chunks * LANES, width)
        values = per_lane[plan.first_lane]
        return values[:, 0] if width == 1 else values


def mark_lanes_share(block: np.ndarray, layout: Layout, names: Sequence[str]) -> None:
    """Row `lanes_share` of every chunk of a packed block: 1 where all the chunk's lanes
    have the same value of each of `names` (NaN agrees with nothing), 0 elsewhere.

    Computed once per run here, instead of comparing the lanes at every control step in
    the compiled loop (measured: that comparison cost DOSMC about 5 %)."""
    rows = block.reshape(block.shape[0], -1, LANES)
    agree = np.ones(block.shape[0], dtype=bool)
    for name in names:
        row = rows[:, layout.rows[name], :]
        agree &= np.all(row == row[:, :1], axis=1)
    rows[:, layout.rows["lanes_share"], :] = agree[:, None]


@dataclass(frozen=True)
class LanePlan:
    """Which sample each lane runs. Padding lanes repeat a sample of their chunk."""

    sample: np.ndarray  # (n_chunks * LANES,) sample index of every lane
    first_lane: np.ndarray  # (B,) the lane whose results are the sample's

    @property
    def n_chunks(self) -> int:
        return self.sample.size // LANES


def lane_plan(batch: int, group: np.ndarray | None = None) -> LanePlan:
    """Chunks of LANES lanes over `batch` samples; with `group` ((B,) or (B, G)), no chunk
    mixes samples of different group values.

    A controller whose compiled step needs one value to be the same across a chunk (the
    DOSMC window length) names that parameter; samples are then chunked per value.
    """
    keys = np.zeros((batch, 1)) if group is None else np.asarray(group, dtype=float)
    keys = keys.reshape(batch, -1)
    lanes: list[np.ndarray] = []
    for value in np.unique(keys, axis=0):
        members = np.flatnonzero(np.all(keys == value, axis=1))
        padding = -members.size % LANES
        lanes.append(np.concatenate([members, np.full(padding, members[-1])]))
    sample = np.concatenate(lanes).astype(np.int64)
    first_lane = np.empty(batch, dtype=np.int64)
    first_lane[sample[::-1]] = np.arange(sample.size - 1, -1, -1)  # smallest lane wins
    return LanePlan(sample, first_lane)
