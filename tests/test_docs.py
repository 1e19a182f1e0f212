"""The API reference builds from the docstrings without a warning and names every public name."""

from __future__ import annotations

import html
import importlib
import importlib.util
import re
import types
import warnings
from pathlib import Path

import pytest

pytest.importorskip("pdoc")
ROOT = Path(__file__).resolve().parents[1]


def _build_script():
    spec = importlib.util.spec_from_file_location("jaxkin_build_api", ROOT / "docs" /
                                                  "build_api.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_api_reference_builds_cleanly_and_is_complete(tmp_path):
    build = _build_script()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pages = build.build(tmp_path)
    assert [str(w.message) for w in caught] == []
    modules = build.public_modules()
    assert {"jaxkin", "jaxkin.lie.se3", "jaxkin.workspace", "jaxkin.mr"} <= set(modules)
    by_module = {}
    for name in modules:
        page = tmp_path / (name.replace(".", "/") + ".html")
        assert page in pages, name
        by_module[name] = html.unescape(page.read_text("utf-8"))
    for name, text in by_module.items():
        # The conventions table heads every page, before the module's own docstring.
        assert '<section class="conventions">' in text, name
        head = text.index('<section class="conventions">')
        assert "[angular; linear]" in text[head:text.index("</section>", head)], name
        module = importlib.import_module(name)
        public = getattr(module, "__all__", None)
        assert public, f"{name} has no __all__"
        for member in public:
            value = getattr(module, member)
            if isinstance(value, types.ModuleType):  # a namespace: it has its own page
                assert value.__name__ in by_module, (name, member)
            else:
                assert re.search(rf'id="{re.escape(member)}"', text), (name, member)
