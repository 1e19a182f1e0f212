"""Test configuration: float64 available everywhere, strict dtype promotion, one XLA cache.

Strict promotion turns any silent float32 -> float64 upcast inside jaxkin into an error, so the
"caller's dtype is kept" convention is checked by every test that runs in float32.

Compilation dominates the suite's time, and many test files compile the same programs (the
Panda's FK and Jacobians at the same shapes, from fresh jitted functions). One persistent
compilation cache per run, shared by the xdist workers and fresh each run, compiles each such
program once. Set JAXKIN_TEST_XLA_CACHE=0 to run without it.
"""

import os
import shutil
import tempfile

# XLA:CPU compile time is mostly LLVM's optimisation passes, which the tests' small batches do
# not need: without them a solve_ik + Hessian first call compiled in 11.7 s of CPU instead of
# 18.1 s. Numerics are the same IEEE operations; benchmarks never run under this flag.
# Subprocesses started by tests (the CLI, the sharding child) inherit it.
if "--xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + " --xla_backend_optimization_level=0").strip()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")


_OWNER = False
if os.environ.get("JAXKIN_TEST_XLA_CACHE", "1") == "0":
    _CACHE = None
elif os.environ.get("JAXKIN_TEST_XLA_RUN"):  # an xdist worker: the controller made the directory
    _CACHE = os.environ["JAXKIN_TEST_XLA_RUN"]
else:  # the controller, or a serial run: a fresh directory that the workers inherit
    _CACHE = tempfile.mkdtemp(prefix="jaxkin-test-xla-")
    os.environ["JAXKIN_TEST_XLA_RUN"] = _CACHE
    _OWNER = True
if _CACHE is not None:
    import jaxkin

    jaxkin.enable_compilation_cache(_CACHE)


def pytest_unconfigure(config):
    if _OWNER:
        shutil.rmtree(_CACHE, ignore_errors=True)
