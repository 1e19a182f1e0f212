"""Build jaxkin's API reference from its docstrings: one HTML page per public module.

    pip install -e ".[docs]"
    python docs/build_api.py [OUT_DIR]          # default docs/api; open OUT_DIR/jaxkin.html

The public modules are `jaxkin` itself (every name in ``jaxkin.__all__``, documented where it
is re-exported), each module listed in ``jaxkin.__all__`` (``so3``, ``se3``, ``workspace``,
...), and ``jaxkin.mr`` and ``jaxkin.cache``. Every page opens with the conventions table of
README.md (the one copy of it). Docstrings are Google style (pdoc's ``google`` format). pdoc's
warnings (an unresolvable annotation, a bad cross-reference) are errors for tests/test_docs.py.
"""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # document this checkout, not another installed jaxkin
    sys.path.insert(0, str(ROOT))
EXTRA_MODULES = ("jaxkin.mr", "jaxkin.cache", "jaxkin.collision.distance",
                 "jaxkin.collision.kernels", "jaxkin.collision.mesh")


def public_modules() -> list[str]:
    """Names of the modules that get a page, `jaxkin` first."""
    import importlib

    import jaxkin

    names = ["jaxkin"]
    for name in jaxkin.__all__:
        value = getattr(jaxkin, name)
        if isinstance(value, types.ModuleType) and value.__name__ not in names:
            names.append(value.__name__)
    for name in EXTRA_MODULES:
        importlib.import_module(name)
        names.append(name)
    return names


def conventions_markdown() -> str:
    """The README's "Conventions" section (heading included), as markdown."""
    readme = (ROOT / "README.md").read_text("utf-8")
    match = re.search(r"^## Conventions\n.*?(?=^## )", readme, re.S | re.M)
    if match is None:
        raise RuntimeError("README.md has no '## Conventions' section")
    return match.group(0)


def _resolve_namedtuple_annotations(module_names: list[str]) -> None:
    """Give NamedTuple constructors their fields' evaluated types.

    A NamedTuple's generated ``__new__`` carries the field annotations as strings (these modules
    use ``from __future__ import annotations``) but lives in a synthetic namespace, where pdoc
    cannot evaluate ``np.ndarray``; the class's own module can (`typing.get_type_hints`).
    """
    import importlib
    import typing

    for name in module_names:
        for value in vars(importlib.import_module(name)).values():
            if isinstance(value, type) and issubclass(value, tuple) and hasattr(value, "_fields"):
                hints = typing.get_type_hints(value)
                new = value.__new__
                new.__annotations__ = {k: hints.get(k, v) for k, v in
                                       getattr(new, "__annotations__", {}).items()}


def build(out_dir: str | Path) -> list[Path]:
    """Render every public module to `out_dir`; returns the HTML pages written."""
    import pdoc
    import pdoc.extract
    import pdoc.render
    import pdoc.render_helpers

    pdoc.render.configure(docformat="google", show_source=False, search=False,
                          template_directory=ROOT / "docs" / "templates",
                          footer_text="jaxkin API reference, built from the docstrings")
    pdoc.render.env.globals["conventions"] = pdoc.render_helpers.to_html(conventions_markdown())
    out = Path(out_dir)
    walked = set(pdoc.extract.walk_specs(["jaxkin"]))  # pdoc adds the submodules in __all__
    specs = [m for m in public_modules() if m == "jaxkin" or m not in walked]
    _resolve_namedtuple_annotations(public_modules())
    pdoc.pdoc(*specs, output_directory=out)
    return sorted(out.rglob("*.html"))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else ROOT / "docs" / "api"
    pages = build(out)
    print(f"{len(pages)} pages in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
