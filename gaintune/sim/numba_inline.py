"""Numba's IR inlining in linear time: one copy of a function's scope per copy of its IR.

The kernels inline every stage and law at the IR level (`inline="always"`): without it
numba passes the blocks' arrays across real calls, with reference counting in the lane
loops, and the DOSMC kernel ran 2.8x slower (measured single-threaded: 6.5 M against
18.3 M control steps per CPU second). But numba's inliner copies a callee's IR block by
block, each block with a fresh `copy.deepcopy`, and every block refers to the function's
scope, which holds every variable of the function: each block copied the whole scope
again. Over the nested stages of a kernel (kernel -> control chunk -> two lane loops
-> the controller's step -> its laws) that was most of the compile time.

`install` gives numba's inliner a `copy` module whose `deepcopy` copies the blocks of one
IR with a shared memo, as `copy.deepcopy(ir.blocks)` would in one call: the scope and its
variables are copied once per IR, and the copies share them the way the original blocks
do. A block seen a second time starts a new copy (the inliner copies the same IR twice,
and each copy must be its own). The inlined IR, and so the machine code, is unchanged:
`tests/test_kernel_cache.py` checks the kernels' results against the plain inliner's.
"""

from __future__ import annotations

import copy
from types import ModuleType
from typing import Any

from numba.core import inline_closurecall, ir


class _SharedScopeCopy(ModuleType):
    """Stands in for the `copy` module inside `numba.core.inline_closurecall`."""

    def __init__(self) -> None:
        super().__init__("copy")
        self._scope: Any = None
        self._memo: dict[int, Any] = {}

    def deepcopy(self, x: Any, memo: dict[int, Any] | None = None) -> Any:
        if memo is not None or not isinstance(x, ir.Block):
            return copy.deepcopy(x, memo)
        if x.scope is not self._scope or id(x) in self._memo:  # another IR, or a new copy
            self._scope, self._memo = x.scope, {}
        return copy.deepcopy(x, self._memo)

    def __getattr__(self, name: str) -> Any:
        return getattr(copy, name)


def install() -> None:
    """Make numba's inliner copy IR with a shared memo (idempotent)."""
    if not isinstance(inline_closurecall.copy, _SharedScopeCopy):
        inline_closurecall.copy = _SharedScopeCopy()
