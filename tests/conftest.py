"""Test configuration: float64 available everywhere, strict dtype promotion.

Strict promotion turns any silent float32 -> float64 upcast inside jaxkin into an error, so the
"caller's dtype is kept" convention is checked by every test that runs in float32.
"""

import os

# XLA:CPU compile time is mostly LLVM's optimisation passes, which the tests' small batches do
# not need. Measured on a quiet 2-core machine (2026-12-22): test_mr_ch45 + test_kernel took
# 113 s wall / 133 s CPU with the flag and 134 s / 170 s without. Numerics are the same IEEE
# operations; benchmarks never run under it. Subprocesses started by tests inherit it.
if "--xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + " --xla_backend_optimization_level=0").strip()


def _xla_knows(flag: str) -> bool:
    """Whether the installed jaxlib's XLA has `flag` (XLA aborts on an unknown XLA_FLAGS name)."""
    import importlib.util
    import mmap
    import pathlib

    spec = importlib.util.find_spec("jaxlib")
    if spec is None or spec.origin is None:
        return False
    for lib in sorted(pathlib.Path(spec.origin).parent.glob("*.so"),
                      key=lambda p: p.name != "libjax_common.so"):
        with open(lib, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
            if m.find(flag.encode()) != -1:
                return True
    return False


# XLA:CPU's newer fusion emitters (MLIR-based, the default in jaxlib 0.10) take about twice
# as long to compile kinematics programs as the classic LLVM IR emitters: measured on one core
# (2026-12-22), the first UR5 solve_ik call compiled in 4.7 s with them and 2.3 s without, the
# L-BFGS one in 12.1 s and 8.3 s. The tests' programs are small, so the emitters' run-time gains
# do not matter here. Elementwise results may differ in the last bits (another implementation
# of the same functions); the tolerances are unchanged. jaxkin's own top-level programs
# (jaxkin.compiled) already use the classic emitters; the flag extends that to the programs
# the tests build themselves (jit/grad/vmap of jaxkin functions). Benchmarks never set it.
if ("xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", "")
        and _xla_knows("xla_cpu_use_fusion_emitters")):
    os.environ["XLA_FLAGS"] += " --xla_cpu_use_fusion_emitters=false"

# The CLI turns on JAX's persistent compilation cache in the user's cache directory, and
# in-process `cli.main` calls would leave it on for the rest of their xdist worker: both
# workers then read and write one directory at once, and a worker segfaulted in JAX's cache
# read (compilation_cache.get_executable_and_time). Tests that check the cache give it a
# private directory and turn it on themselves (test_cache, test_cli's subprocesses).
os.environ["JAXKIN_NO_CACHE"] = "1"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
