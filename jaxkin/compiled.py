"""How jaxkin compiles its largest programs: `jax.jit` plus the XLA options chosen for them.

`program(fn, **jit_kwargs)` is `jax.jit(fn, **jit_kwargs)` that, called at top level (no
tracer among its arguments), compiles with `OPTIONS`; called under a user's `jit`, `grad` or
`vmap` it is the plain jit, and the user's compilation decides (JAX accepts compiler options
only on a top-level jit); to keep the options for a function of your own that calls jaxkin,
jit it with `program` instead of `jax.jit`. If the installed XLA does not know an option, the
first call says so with a warning and every call from then on uses the plain jit.

`OPTIONS` turns off XLA:CPU's fusion emitters (the default in current jaxlibs) for the
program, so it is compiled by the classic loop emitters: measured on two 2-core machines,
the batched IK loop of `solve_ik` compiled in 50-90% of the time with them, ran as fast
within the machines' noise, and gave the same answers to rounding; the kinematics kernels
compiled in about half the time and ran as fast or faster (`benchmarks/bench_ik.py
--emitters` times both in one run). The option names an XLA:CPU code path and changes
nothing on other backends.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Callable

import jax

__all__ = ["OPTIONS", "SOLVER_OPTIONS", "program", "use_options"]

OPTIONS = {"xla_cpu_use_fusion_emitters": False}
"""XLA compile options of `program`s (module docstring)."""


def _flag_set(name: str) -> bool:
    """Whether the process's XLA_FLAGS set `name` (an explicit flag wins over our options)."""
    return f"--{name}=" in os.environ.get("XLA_FLAGS", "")


SOLVER_OPTIONS = {**OPTIONS, **({} if _flag_set("xla_backend_optimization_level")
                                else {"xla_backend_optimization_level": 1})}
"""Options of the IK programs (`solve_ik`, `solve_ik_path`): `OPTIONS` with LLVM at -O1,
unless XLA_FLAGS sets ``--xla_backend_optimization_level`` itself (then that level applies).

Most of an IK program is its loop's bookkeeping (the queue of elements, re-seeding, the best
iterate), small arrays where LLVM's -O2 loop optimisations buy nothing, and the solve's
compile time is mostly LLVM's. Measured on a 2-core EPYC (Panda, float32, defaults): the
first 1,024-target `solve_ik` compiled in 9.1-11.2 s at -O1 against 13.8-14.2 s at -O2, and
a single target in 6.3-7.9 s against 9.6-10.0 s, with the same success rates and the same
solve times within the machine's noise."""

_STATE = {"enabled": True}


def use_options(flag: bool = True) -> None:
    """Compile `program`s with their options (True, the default) or with XLA's defaults
    (False), from the next call on; for comparisons (`benchmarks/bench_ik.py --emitters`)."""
    _STATE["enabled"] = bool(flag)


def _traced(args, kwargs) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((args, kwargs)))


def program(fn: Callable | None = None, /, *, options: dict | None = None, **jit_kwargs):
    """`jax.jit` with compile `options` (default `OPTIONS`) at top level (module docstring);
    usable as a decorator, with or without keywords (``@program(static_argnames=...)``).

    The result has ``.plain`` and ``.tuned``, the two jitted functions it chooses between.
    """
    if fn is None:
        return functools.partial(program, options=options, **jit_kwargs)
    options = dict(OPTIONS if options is None else options)
    tuned = jax.jit(fn, compiler_options=options, **jit_kwargs)
    plain = jax.jit(fn, **jit_kwargs)
    known = {"yes": True}

    @functools.wraps(fn)
    def call(*args, **kwargs):
        if not (_STATE["enabled"] and known["yes"]) or _traced(args, kwargs):
            return plain(*args, **kwargs)
        try:
            return tuned(*args, **kwargs)
        except jax.errors.JaxRuntimeError as e:
            if "No such compile option" not in str(e):
                raise
            known["yes"] = False
            warnings.warn(f"jaxkin: this XLA has no compile option among {sorted(options)}; "
                          f"{fn.__name__} compiles with XLA's defaults", RuntimeWarning,
                          stacklevel=2)
            return plain(*args, **kwargs)

    call.plain, call.tuned = plain, tuned
    return call
