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

# The CLI turns on JAX's persistent compilation cache in the user's cache directory, and
# in-process `cli.main` calls would leave it on for the rest of their xdist worker: both
# workers then read and write one directory at once, and a worker segfaulted in JAX's cache
# read (compilation_cache.get_executable_and_time). Tests that check the cache give it a
# private directory and turn it on themselves (test_cache, test_cli's subprocesses).
os.environ["JAXKIN_NO_CACHE"] = "1"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
