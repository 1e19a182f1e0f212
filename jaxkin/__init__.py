"""jaxkin: differentiable, batched robot kinematics on JAX.

Conventions used everywhere:

* twists, screw axes and wrenches are 6-vectors ordered [angular; linear] (Modern Robotics);
* unit quaternions are [w, x, y, z];
* poses are 4x4 homogeneous matrices, rotations 3x3;
* batch dimensions are any number of leading axes, broadcast like NumPy;
* the caller's float dtype is kept (float32 by default, float64 with x64 enabled).

Import the Lie-group modules as namespaces (``from jaxkin import so3, se3``): their functions
share names (``so3.exp``, ``se3.exp``).

Compiled programs can persist between processes: `enable_compilation_cache()` turns on JAX's
persistent compilation cache in a user cache directory (the ``jaxkin`` command does so by
default).

Names are imported on first use (PEP 562): `import jaxkin` costs milliseconds and imports no
JAX until a name that needs it is touched. The public names are the import lines of
``jaxkin/__init__.pyi``, which type checkers read as well.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"


def _read_stub() -> dict[str, tuple[str, str]]:
    """{public name: (module, attribute)} from the ``from M import A as A`` lines of the stub."""
    import ast
    import pathlib

    tree = ast.parse(pathlib.Path(__file__).with_suffix(".pyi").read_text("utf-8"))
    table = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module:
            for alias in node.names:
                table[alias.asname or alias.name] = (node.module, alias.name)
    return table


_EXPORTS = _read_stub()
__all__ = sorted(_EXPORTS)
_SUBPACKAGES = ("ik", "kinematics", "lie", "model")


def __getattr__(name: str):
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        parent = None if module == __name__ else importlib.import_module(module)
        if parent is not None and hasattr(parent, attr):
            value = getattr(parent, attr)
        else:  # a submodule (of jaxkin, or one its package does not import itself)
            value = importlib.import_module(f"{module}.{attr}")
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS) | set(_SUBPACKAGES))
