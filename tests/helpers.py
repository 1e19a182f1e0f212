"""Shared tolerances and small utilities for the test suite (one table, used everywhere)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

DTYPES = (jnp.float32, jnp.float64)
BATCH_SHAPES = ((), (1,), (3, 1, 2))

# Absolute/relative tolerance per dtype for values that are O(1).
TOL = {jnp.float32: 1e-5, jnp.float64: 1e-10}
# Finite-difference checks (float64 only).
FD_TOL = 1e-4


def tol(dtype) -> float:
    return TOL[jnp.dtype(dtype).type]


def assert_close(actual, expected, dtype=jnp.float64, scale: float = 1.0) -> None:
    """Compare with the dtype's tolerance (times `scale`), absolute and relative."""
    t = tol(dtype) * scale
    np.testing.assert_allclose(np.asarray(actual, np.float64), np.asarray(expected, np.float64),
                               rtol=t, atol=t)


def key(seed: int = 0) -> jax.Array:
    return jax.random.PRNGKey(seed)


def random_rotvec(seed: int, shape, scale: float = np.pi, dtype=np.float64) -> np.ndarray:
    """Rotation vectors with angle uniform in [0, scale) and uniform random axis."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(*shape, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = rng.uniform(0.0, scale, size=(*shape, 1))
    return (axis * angle).astype(dtype)


def swap_halves(x):
    """Swap the 3-blocks of a 6-vector (or the rows/cols of a 6x6): angular <-> linear first.

    jaxlie and Pinocchio order twists (linear, angular); jaxkin and Modern Robotics order them
    (angular, linear). This is the one place the tests convert between the two.
    """
    x = np.asarray(x)
    if x.shape[-2:] == (6, 6):
        idx = np.r_[3:6, 0:3]
        return x[..., idx, :][..., :, idx]
    return np.concatenate([x[..., 3:6], x[..., 0:3]], axis=-1)


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(name: str):
    """examples/NAME.py imported as a module (its main() is then called in-process)."""
    spec = importlib.util.spec_from_file_location(f"jaxkin_example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
