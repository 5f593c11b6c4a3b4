"""`exp` that LLVM can vectorise in the loop over a chunk's lanes: glibc's libmvec.

Numba lowers `math.exp` to LLVM's `llvm.exp.f64`, which LLVM can only call from libm one
lane at a time, because pip's llvmlite has no vector math library (no SVML; LLVM 22's
`-vector-library` option is not exposed either). `exp` below is the same function for
numba's typing, compiled as a call to a scalar `exp` that declares glibc's AVX2 variant
`_ZGVdN4v_exp` (libmvec, glibc >= 2.22) as its 4-lane version through the call's
"vector-function-abi-variant" attribute, the mechanism of OpenMP's `declare simd`: the
loop vectoriser then calls the 4-lane function on four lanes at once, and a loop it
does not vectorise calls libm's scalar `exp`. glibc documents libmvec's `exp` within 4
ulp; against libm it differs by up to 3 ulp on a third of the arguments
(tests/test_vector_math.py), so a DOSMC run differs from one with libm's in the last
digits (`gaintune report studies/paper` with fixed gains: 1.2e-7 relative at most).

Where libmvec or AVX2 is missing, `exp` is libm's, as before. The machine code numba
caches refers to both symbols by name, and a cached function is loaded without compiling
anything, so importing this module makes them resolvable (`load`: it opens glibc's
libmvec and writes nothing), before any function that uses `exp` can be loaded.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Callable
from functools import cache
from typing import Any

import llvmlite.binding as llvm
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

SCALAR = "gaintune_exp"  # libm's exp, under a name LLVM's library-call passes do not know
# x86-64 vector function ABI: 'd' (AVX2), 'N' (unmasked), 4 lanes, one vector argument
ABI_4_LANES = "_ZGVdN4v_"
VECTOR = f"{ABI_4_LANES}exp"  # glibc's AVX2 exp of 4 doubles
LIBMVEC = "libmvec.so.1"


@cache
def load() -> bool:
    """Make both symbols resolvable in this process; whether the 4-lane one is there."""
    libm = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
    llvm.add_symbol(SCALAR, ctypes.cast(libm.exp, ctypes.c_void_p).value)
    if "avx2" not in llvm.get_host_cpu_features().flatten():
        return False
    try:
        llvm.load_library_permanently(LIBMVEC)
    except RuntimeError:  # no glibc libmvec: musl, macOS, glibc < 2.22
        return False
    return llvm.address_of_symbol(VECTOR) is not None


def _declare(module: ir.Module, vectorised: bool) -> ir.Function:
    double = ir.DoubleType()
    scalar = cgutils.get_or_insert_function(module, ir.FunctionType(double, [double]), SCALAR)
    if "nounwind" in scalar.attributes:
        return scalar  # declared earlier in this module
    scalar.attributes.add("nounwind")
    scalar.attributes.add("readnone")  # no memory access: the loop's accesses stay analysable
    if not vectorised:
        return scalar
    # a string attribute: llvmlite only lists keyword attributes, so the set's own `add`
    set.add(scalar.attributes, f'"vector-function-abi-variant"="{ABI_4_LANES}{SCALAR}({VECTOR})"')
    four = ir.VectorType(double, 4)
    vector = cgutils.get_or_insert_function(module, ir.FunctionType(four, [four]), VECTOR)
    # the vectoriser only uses a variant declared in the module; llvm.compiler.used keeps
    # the declaration alive through the passes before it (as clang does for `declare simd`)
    pointer = ir.IntType(8).as_pointer()
    used = ir.GlobalVariable(module, ir.ArrayType(pointer, 1), "llvm.compiler.used")
    used.linkage = "appending"
    used.section = "llvm.metadata"
    used.initializer = ir.Constant(ir.ArrayType(pointer, 1), [vector.bitcast(pointer)])
    return scalar


@intrinsic
def _exp(typingctx: Any, x: Any) -> Any:
    if x != types.float64:
        return None

    def codegen(context: Any, builder: ir.IRBuilder, signature: Any, args: Any) -> Any:
        return builder.call(_declare(builder.module, load()), args)

    return types.float64(types.float64), codegen


exp: Callable[[float], float] = _exp  # type: ignore[assignment]  # e**x of a float64, vectorised


load()
