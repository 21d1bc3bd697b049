"""A first run's numba compilation on two cores: the kernels of a study compiled ahead.

With an empty numba cache (a fresh install) a study spends most of its time compiling
its kernels, one after the other, on one core. :func:`compile_ahead` compiles them
before the study instead, split in two groups of about equal compile time: a child
process compiles one group, which numba writes to its on-disk cache, while this
process compiles the other; this process then loads the child's group from that cache.
The kernels are compiled by calling the public functions on a few poses, so each gets
exactly the signature the study's own calls give it.

Nothing runs in a child unless some kernel is missing from the cache: a warm run only
loads this process's kernels a little earlier than the study would. The child is only
a help: where it cannot start, fails or is killed, this process compiles its group as
a run without it would (numba writes each cache file under a temporary name and renames
it, so a half-written one is never read; the child is killed if the command stops).
Numba decides where the cache lies (``NUMBA_CACHE_DIR``, else beside the sources, else
the user's cache folder) and the child, with this process's environment, uses the same
place.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from robometry.errors import RobometryError
from robometry.kinematics import _ik_kernels, _kernels
from robometry.kinematics.fk import fk, kernel_chain
from robometry.kinematics.ik import ik_all, ik_solver_kind
from robometry.kinematics.jacobian import identification_jacobian
from robometry.robot import RobotModel, load_robot
from robometry.spatial import FloatArray
from robometry.stiffness import Payload, gravity_torques

CHILD_TIMEOUT_S = 600.0
"""The longest this process waits for the child (its group compiles in well under it)."""


def _calls(steps: Iterable[Callable[[], object]]) -> None:
    """Each step in turn; one that does not apply to the robot (say, gravity without
    link masses) raises and is skipped. Only compilation is at stake here, no result:
    whatever a step meets, the study meets again and reports in its own words."""
    for step in steps:
        with contextlib.suppress(Exception):
            step()


def _here(model: RobotModel) -> None:
    """This process's group: gravity and the identification Jacobian (they share the
    block kernels of the general chain)."""
    q = _two_poses(model)
    _calls([lambda: gravity_torques(model, q, Payload(1.0, np.zeros(3))),
            lambda: identification_jacobian(model, q)])


def _child_group(model: RobotModel) -> None:
    """The child's group: forward kinematics (a batch, poses and positions; a study
    makes no one-pose call) and the closed-form IK, where the arm has one. (A study's
    workspace maps run their one-parameter variants through the batched FK unless they
    are large, ``row_variants.FUSED_MIN``: the fused kernel is left to the maps that
    use it.)"""
    q = _two_poses(model)
    steps: list[Callable[[], object]] = [lambda: fk(model, q),
                                         lambda: fk(model, q, positions=True)]
    if ik_solver_kind(model) is not None:
        steps.append(lambda: ik_all(model, np.repeat(np.eye(4)[None], 2, axis=0),
                                    polish=False))
    _calls(steps)


def _two_poses(model: RobotModel) -> FloatArray:
    """Two joint vectors at the middle of the joint ranges (a batch, as the study's)."""
    return np.repeat(0.5 * (model.q_min + model.q_max)[None], 2, axis=0)


def _kernels_of(model: RobotModel) -> Iterable[Any]:
    """The dispatchers the two groups compile."""
    batch = ((_kernels.rx6_mdh,) if kernel_chain(model, model.q_min, None).rx6
             else (_kernels.fk_mdh, _kernels.fk_positions_mdh))
    yield from (*batch, _kernels.gravity_torques_mdh, _kernels.identification_chain)
    kind = ik_solver_kind(model)
    if kind is not None:
        yield _ik_kernels.ik_spherical if kind == "spherical-wrist" else _ik_kernels.ik_ur


def _cached(dispatcher: Any) -> bool:
    """Whether numba's on-disk cache holds a compilation of ``dispatcher`` for this
    numba version and source. Read through numba's cache object (not a public
    interface): where that fails, say cached, so that nothing is started."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # numba without a cache here (NUMBA_DISABLE_JIT, another version)
        return True


def _writable(dispatcher: Any) -> bool:
    """Whether numba can write ``dispatcher``'s cache folder (tried with a file, as
    numba does: permission bits say nothing for root or on a read-only mount)."""
    try:
        tempfile.TemporaryFile(dir=dispatcher._cache._cache_path).close()
    except Exception:  # no such folder, read-only, or numba without a cache here
        return False
    return True


def _start_child(robot: str) -> subprocess.Popen[bytes] | None:
    """The child compiling :func:`_child_group`, quiet; None where it cannot start."""
    try:
        return subprocess.Popen([sys.executable, "-m", __name__, robot],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:
        return None


def compile_ahead(robot: str) -> bool:
    """Compile (or load from numba's cache) the kernels a study of ``robot`` (a built-in
    name or a robot file, as ``load_robot`` takes it) uses, half of them in a child
    process when some are not cached. Returns whether some were not cached. A robot
    that does not load is left to the study, which reports it."""
    try:
        model = load_robot(robot)
    except RobometryError:
        return False
    kernels = list(_kernels_of(model))
    cold = not all(_cached(d) for d in kernels)
    # a cache the child cannot write would only make it compile for nothing
    child = _start_child(robot) if cold and all(_writable(d) for d in kernels) else None
    try:
        _here(model)
        if child is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):  # then killed below
                child.wait(timeout=CHILD_TIMEOUT_S)
    finally:  # also on an interrupt: no child outlives the command
        if child is not None and child.poll() is None:
            child.kill()
            child.wait()
    _child_group(model)  # loads what the child wrote; compiles what it did not
    return cold


if __name__ == "__main__":
    _child_group(load_robot(sys.argv[1]))
