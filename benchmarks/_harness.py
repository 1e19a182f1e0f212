"""Shared timing utilities for the scripts in `benchmarks/` (Lie groups, FK, Jacobians, IK).

The rules every benchmark follows (STYLE.md section 10): compile time is measured apart from
run time, every timed call ends in `jax.block_until_ready`, the statistic reported is the
median over repeats, peers run side by side in the same process, and nothing is asserted.

Typical use::

    from _harness import device_info, print_header, print_table, timeit

    stats = timeit(my_fn, x, repeats=20, warmup=2)   # jits `my_fn` unless already jitted
    print_table([{"op": "exp", "ms": stats["median_s"] * 1e3}], ["op", "ms"])
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import numpy as np


def _fresh_jit(fn: Callable, compiler_options: Mapping[str, Any] | None = None) -> Any:
    """A new `jax.jit` wrapper around `fn` (jitted or not), compiled with `compiler_options`.

    jax caches executables per wrapped function object, so re-jitting `fn` itself after any
    earlier call (e.g. while preparing inputs) would report a cache hit as the compile time.
    A fresh closure misses that cache, so `compile_s` is a cold trace + lower + compile.
    """
    return jax.jit(lambda *args: fn(*args),
                   compiler_options=None if compiler_options is None else dict(compiler_options))


def timeit(fn: Callable, *args: Any, repeats: int = 20, warmup: int = 2,
           compiler_options: Mapping[str, Any] | None = None) -> dict[str, float]:
    """Time a jitted call: compile time apart, then the median of `repeats` steady-state calls.

    `fn` (jitted or not) is wrapped in a fresh `jax.jit`, and compile time is the wall time of
    `.lower(*args).compile()` on it: tracing, lowering and XLA compilation, cold (no cache hit
    from earlier calls of `fn`; the persistent compilation cache, if enabled, still applies).
    The compiled executable is then called `warmup` times untimed and `repeats` times timed;
    each timed call ends with `jax.block_until_ready` on the whole output pytree, so
    asynchronous dispatch does not hide work.

    Args:
        fn: function of `args` returning a pytree of arrays (jaxlie objects are fine).
        *args: inputs, already on device (call `jax.device_put` first so the transfer is not
            timed).
        repeats: number of timed calls.
        warmup: number of untimed calls before timing starts.
        compiler_options: XLA options for the wrapping jit (None: XLA's defaults). A jaxkin
            entry point called at top level compiles with `jaxkin.compiled.OPTIONS`; pass
            those to time it as it runs when called, since under the wrapper's jit it is a
            nested jit and the wrapper's options decide.
    Returns:
        dict with `median_s`, `p95_s`, `min_s` (per call, seconds), `compile_s` (seconds) and
        `repeats`.
    """
    if repeats < 1:
        raise ValueError(f"repeats: expected >= 1, got {repeats}")
    jitted = _fresh_jit(fn, compiler_options)

    t0 = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    compile_s = time.perf_counter() - t0

    for _ in range(warmup):
        jax.block_until_ready(compiled(*args))

    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)

    return {
        "median_s": statistics.median(times),
        "p95_s": float(np.percentile(times, 95)),
        "min_s": min(times),
        "compile_s": compile_s,
        "repeats": repeats,
    }


def device_info() -> dict[str, str]:
    """What the numbers were measured on: jax version, backend, device kind and count, host."""
    devices = jax.devices()
    return {
        "jax": jax.__version__,
        "jaxlib": getattr(jax.lib, "__version__", None) or _jaxlib_version(),
        "backend": jax.default_backend(),
        "device": devices[0].device_kind if devices else "none",
        "n_devices": str(len(devices)),
        "x64": str(bool(jax.config.jax_enable_x64)),
        "host": f"{platform.machine()} {platform.processor() or platform.system()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}",
    }


def _jaxlib_version() -> str:
    try:
        import jaxlib

        return jaxlib.__version__
    except Exception:  # pragma: no cover - purely informational
        return "unknown"


def print_header(title: str, extra: Mapping[str, Any] | None = None) -> None:
    """Print a title line plus `device_info()` (and any `extra` key/values) as `key: value`."""
    print(title)
    info: dict[str, Any] = dict(device_info())
    if extra:
        info.update(extra)
    width = max(len(k) for k in info)
    for k, v in info.items():
        print(f"  {k:<{width}} : {v}")
    print()


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int | np.integer):
        return f"{int(v):,}"
    if isinstance(v, float | np.floating):
        v = float(v)
        if v != v:  # NaN
            return "nan"
        a = abs(v)
        if a == 0:
            return "0"
        if a >= 100:
            return f"{v:,.0f}"
        if a >= 10:
            return f"{v:.1f}"
        if a >= 0.01:
            return f"{v:.3f}"
        return f"{v:.2e}"
    return str(v)


def print_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """Print `rows` (dicts) as a Markdown table with the given `columns`; return the text.

    Floats get ~3 significant figures, missing keys print as `-`. Markdown so the output can be
    pasted into a PR or an issue unchanged.
    """
    cells = [[_fmt(r.get(c)) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]

    def line(items: Sequence[str], align_right: bool) -> str:
        parts = []
        for i, (s, w) in enumerate(zip(items, widths, strict=True)):
            parts.append(s.rjust(w) if align_right and i > 0 else s.ljust(w))
        return "| " + " | ".join(parts) + " |"

    out = [line(list(columns), False), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(row, True) for row in cells]
    text = "\n".join(out)
    print(text)
    return text
