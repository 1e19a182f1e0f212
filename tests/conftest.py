"""Test configuration: float64 available everywhere, strict dtype promotion.

Strict promotion turns any silent float32 -> float64 upcast inside jaxkin into an error, so the
"caller's dtype is kept" convention is checked by every test that runs in float32.
"""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
