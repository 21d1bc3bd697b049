"""compile_ahead: a child process only for a cold, writable numba cache; without the
child every kernel still compiles (or loads) in this process."""

from __future__ import annotations

import subprocess
from typing import Any

import pytest

import robometry
from robometry.kinematics import _ik_kernels, _kernels
from robometry.study import compile_ahead


class _StartedError(Exception):
    pass


def _no_child(*args: Any, **kwargs: Any) -> None:
    raise _StartedError(args)


def _cannot_start(*args: Any, **kwargs: Any) -> None:
    raise OSError("no processes left")


def _kernels_compiled() -> list[str]:
    kernels = list(compile_ahead._kernels_of(robometry.load_robot("abb-irb1410")))
    assert {_kernels.rx6_mdh, _kernels.gravity_torques_mdh,
            _kernels.identification_chain, _ik_kernels.ik_spherical} <= set(kernels)
    return [d.__name__ for d in kernels if not d.signatures]


def test_warm_cache_starts_no_child(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(subprocess, "Popen", _cannot_start)
    compile_ahead.compile_ahead("abb-irb1410")  # fills the cache (here) if it was empty
    monkeypatch.setattr(subprocess, "Popen", _no_child)
    assert compile_ahead.compile_ahead("abb-irb1410") is False
    assert _kernels_compiled() == []


def test_cold_cache_without_child_compiles_here(monkeypatch: pytest.MonkeyPatch) -> None:
    started: list[object] = []

    def fail(*args: Any, **kwargs: Any) -> None:
        started.append(args)
        raise OSError("no processes left")

    monkeypatch.setattr(compile_ahead, "_cached", lambda d: d is not _kernels.rx6_mdh)
    monkeypatch.setattr(subprocess, "Popen", fail)
    assert compile_ahead.compile_ahead("abb-irb1410") is True
    assert len(started) == 1  # tried, failed: this process did the child's group
    assert _kernels_compiled() == []


def test_unwritable_cache_starts_no_child(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compile_ahead, "_cached", lambda d: False)
    monkeypatch.setattr(compile_ahead, "_writable", lambda d: False)
    monkeypatch.setattr(subprocess, "Popen", _no_child)
    assert compile_ahead.compile_ahead("abb-irb1410") is True


def test_robot_that_does_not_load_is_left_to_the_study(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(subprocess, "Popen", _no_child)
    assert compile_ahead.compile_ahead("no-such-robot") is False


def test_cache_folder_is_tried_with_a_file(tmp_path: Any) -> None:
    class Cache:
        _cache_path = str(tmp_path)

    class Dispatcher:
        _cache = Cache()

    assert compile_ahead._writable(Dispatcher())
    Cache._cache_path = str(tmp_path / "missing")
    assert not compile_ahead._writable(Dispatcher())
