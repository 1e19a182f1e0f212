"""jaxkin.compiled.program: jax.jit with jaxkin's compile options at top level only."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import compiled


def _f(x, k):
    return jnp.sin(x) * k + jnp.cumsum(x)


def _fresh():
    """A new function object each time: JAX shares compiled-program caches between jit
    objects of the same function, so cache sizes are only read on fresh ones."""
    def f(x, k):
        return _f(x, k)
    return f


def test_top_level_calls_use_the_options_and_agree_with_plain_jit():
    f = compiled.program(_fresh(), static_argnames=("k",))
    x = jnp.linspace(-3.0, 3.0, 64)
    np.testing.assert_allclose(f(x, k=2.0), jax.jit(_f, static_argnames=("k",))(x, k=2.0),
                               rtol=1e-6, atol=1e-6)
    assert f.tuned._cache_size() == 1  # the call compiled the tuned program


def test_traced_callers_get_the_plain_jit():
    """JAX refuses compiler options on a nested jit and under grad: those calls go plain."""
    f = compiled.program(_fresh(), static_argnames=("k",))
    x = jnp.linspace(-1.0, 1.0, 8)
    g = jax.grad(lambda x: f(x, k=3.0).sum())(x)
    np.testing.assert_allclose(g, 3.0 * jnp.cos(x) + jnp.arange(8, 0, -1, dtype=x.dtype), rtol=1e-5)
    y = jax.jit(lambda x: f(x, k=3.0))(x)
    np.testing.assert_allclose(y, _f(x, 3.0), rtol=1e-6, atol=1e-6)
    assert f.tuned._cache_size() == 0


def test_an_unknown_option_warns_once_and_falls_back():
    f = compiled.program(_fresh(), options={"xla_jaxkin_no_such_option": True},
                         static_argnames=("k",))
    x = jnp.ones(4)
    with pytest.warns(RuntimeWarning, match="xla_jaxkin_no_such_option"):
        y = f(x, k=1.0)
    np.testing.assert_allclose(y, _f(x, 1.0), rtol=1e-6)
    np.testing.assert_allclose(f(x, k=1.0), y)  # no second warning (filterwarnings=error)


def test_use_options_switches_to_xla_defaults():
    f = compiled.program(_fresh(), static_argnames=("k",))
    x = jnp.ones(5)
    try:
        compiled.use_options(False)
        f(x, k=1.0)
        assert f.tuned._cache_size() == 0
    finally:
        compiled.use_options(True)
    f(x, k=1.0)
    assert f.tuned._cache_size() == 1


def test_an_optimization_level_in_xla_flags_wins_over_the_solver_options():
    """conftest sets --xla_backend_optimization_level=0; the IK programs must not override it
    with their -O1 (and without the flag they ask for -O1)."""
    import os

    assert "--xla_backend_optimization_level=" in os.environ["XLA_FLAGS"]
    assert "xla_backend_optimization_level" not in compiled.SOLVER_OPTIONS
    assert compiled._flag_set("xla_backend_optimization_level")
    saved = os.environ["XLA_FLAGS"]
    try:
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false"
        assert not compiled._flag_set("xla_backend_optimization_level")
    finally:
        os.environ["XLA_FLAGS"] = saved
