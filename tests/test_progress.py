"""jaxkin.progress: tqdm when present, the built-in bar otherwise, silence when disabled."""

from __future__ import annotations

import builtins
import io

import pytest

from jaxkin.progress import progress_bar


@pytest.fixture
def no_tqdm(monkeypatch):
    real_import = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "tqdm" or name.startswith("tqdm."):
            raise ImportError("No module named 'tqdm'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_builtin_bar_writes_a_line_per_tenth_to_a_log(no_tqdm):
    f = io.StringIO()
    with progress_bar(100, "work", unit="chunks", file=f) as bar:
        assert type(bar).__name__ == "_TextBar"
        for _ in range(100):
            bar.update(1)
    lines = f.getvalue().splitlines()
    assert len(lines) == 11  # 0%, 10%, ..., 100%
    assert lines[0].startswith("work:   0% |") and lines[-1].startswith("work: 100% |")
    assert "100/100 chunks" in lines[-1]


def test_builtin_bar_redraws_in_place_on_a_terminal(no_tqdm):
    f = _Tty()
    bar = progress_bar(4, "steps", unit="steps", file=f, min_interval=0.0)
    bar.set_description("steps: FK")
    bar.update(2)
    bar.close()
    text = f.getvalue()
    assert "\n" not in text and text.count("\r") >= 3
    assert "steps: FK:  50% |############            | 2/4 steps" in text
    assert text.endswith("\r\x1b[K")  # the line is cleared when done


def test_disabled_bar_prints_nothing(capsys):
    bar = progress_bar(10, "quiet", enabled=False)
    bar.update(5)
    bar.set_description("x")
    bar.close()
    assert capsys.readouterr() == ("", "")


def test_tqdm_is_used_when_installed():
    tqdm = pytest.importorskip("tqdm")
    f = io.StringIO()
    bar = progress_bar(10, "t", file=f)
    assert isinstance(bar, tqdm.tqdm)
    bar.update(10)
    bar.close()
