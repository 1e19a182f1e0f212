"""jaxkin.enable_compilation_cache: executables land in the directory and are found again."""

from __future__ import annotations

import os
import stat

import jax
import jax.numpy as jnp
import pytest
from jax.experimental.compilation_cache import compilation_cache

import jaxkin
from jaxkin import cache


@pytest.fixture
def restore_jax_cache():
    saved = {k: getattr(jax.config, k) for k in (
        "jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
        "jax_persistent_cache_min_entry_size_bytes")}
    yield
    for k, v in saved.items():
        jax.config.update(k, v)
    compilation_cache.reset_cache()


def test_default_directory_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("JAXKIN_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.default_cache_dir() == tmp_path / "xdg" / "jaxkin" / "xla"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.default_cache_dir() == tmp_path / "home" / ".cache" / "jaxkin" / "xla"
    monkeypatch.setenv("JAXKIN_CACHE_DIR", str(tmp_path / "explicit"))
    assert cache.default_cache_dir() == tmp_path / "explicit"


def test_compiled_programs_are_written_and_read_back(tmp_path, restore_jax_cache):
    directory = jaxkin.enable_compilation_cache(tmp_path / "c")
    assert directory == tmp_path / "c" and stat.S_IMODE(os.stat(directory).st_mode) == 0o700
    robot = jaxkin.robots.planar_3r()
    q = jnp.asarray([0.1, 0.2, 0.3], robot.dtype)

    def make_fk():  # a fresh function object each time (same name): no in-memory cache to hit
        def fk(r, q):
            return jaxkin.link_pose(r, q, "link3")

        return fk

    jax.block_until_ready(jax.jit(make_fk())(robot, q))
    written = set(os.listdir(directory))
    assert any(name.startswith("jit_fk") for name in written)
    # No jax.clear_caches(): it would drop every executable of this test worker. A fresh
    # function traces and lowers anew, so its compile goes to the persistent cache, which must
    # serve it (a hit and no miss below).
    events: list[str] = []

    def listen(event: str, **kwargs) -> None:
        events.append(event)

    jax.monitoring.register_event_listener(listen)
    try:
        compiled = jax.jit(make_fk()).lower(robot, q).compile()
    finally:
        jax.monitoring.unregister_event_listener(listen)
    assert "/jax/compilation_cache/cache_hits" in events
    assert "/jax/compilation_cache/cache_misses" not in events
    assert set(os.listdir(directory)) == written
    assert jnp.allclose(compiled(robot, q), jaxkin.link_pose(robot, q, "link3"))
