"""Batches sharded over devices: one device mesh, the batch axis split across it.

Every batched entry point of jaxkin (`forward_kinematics`, `link_pose`, `jacobian`, `solve_ik`,
the workspace sampler) is elementwise along the batch axes: no batch element ever reads
another's data. So a batch sharded along its leading axis over a 1-D device mesh is computed
where it lies, and under `jax.jit` XLA's sharding propagation gives the outputs the same batch
sharding, with no collective (all-gather, all-reduce) in the compiled program
(tests/test_sharding.py checks both). Nothing here is needed on one device.

Typical use, one process with all its local devices::

    mesh = jaxkin.batch_mesh()                      # 1-D mesh over jax.devices(), axis "batch"
    q = jaxkin.shard_batch(q, mesh)                 # (B, n) split in len(mesh.devices) blocks
    T = jax.jit(jaxkin.forward_kinematics)(robot, q)  # (B, L, 4, 4), same split
    T.sharding                                      # NamedSharding(mesh, P("batch"))

Several processes (hosts): call ``jax.distributed.initialize(coordinator, num_processes,
process_id)`` first in every process, then ``batch_mesh()`` spans every process's devices
(`jax.devices()` is global) and `shard_process_local_batch` assembles each process's own rows
into one global array; examples/two_process.py runs this as two CPU processes on one machine.

The split is pad-free: the batch length must be a multiple of the number of devices
(`ValueError` otherwise). `pad_batch` repeats the last row up to a multiple and returns the
number of valid rows, for callers who want to drop the padding afterwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["BATCH_AXIS", "batch_mesh", "batch_sharding", "shard_batch", "pad_batch",
           "shard_process_local_batch"]

BATCH_AXIS = "batch"
"""Name of the mesh axis that `batch_mesh` creates and the batch axis is sharded over."""


def batch_mesh(devices: Sequence[jax.Device] | None = None, axis_name: str = BATCH_AXIS) -> Mesh:
    """A 1-D device mesh for data-parallel batches.

    Args:
        devices: the devices, in order (default `jax.devices()`: every device of every
            process once `jax.distributed.initialize` has run, else the local ones).
        axis_name: the mesh axis name.
    Returns:
        `jax.sharding.Mesh` of shape (len(devices),) with axis `axis_name`.
    """
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices: expected at least one device, got none")
    return Mesh(np.array(devices, dtype=object), (axis_name,))


def _batch_axis_name(mesh: Mesh) -> str:
    if len(mesh.axis_names) != 1:
        raise ValueError(
            f"mesh: expected a 1-D mesh (batch_mesh()), got axes {mesh.axis_names} of shape "
            f"{tuple(mesh.devices.shape)}")
    return mesh.axis_names[0]


def batch_sharding(mesh: Mesh | None = None, ndim: int = 1, axis: int = 0) -> NamedSharding:
    """NamedSharding that splits axis `axis` of an `ndim`-D array over a 1-D mesh.

    Args:
        mesh: a 1-D mesh (default `batch_mesh()`).
        ndim: rank of the arrays it will describe.
        axis: the sharded axis (negative counts from the end).
    Returns:
        ``NamedSharding(mesh, PartitionSpec(None, ..., axis_name, ...))``; other axes replicated.
    """
    mesh = batch_mesh() if mesh is None else mesh
    name = _batch_axis_name(mesh)
    if not -ndim <= axis < ndim:
        raise ValueError(f"axis: expected an axis of a {ndim}-D array, got {axis}")
    spec = [None] * ndim
    spec[axis % ndim] = name
    return NamedSharding(mesh, PartitionSpec(*spec))


def _check_divisible(shape: tuple[int, ...], axis: int, n: int, what: str) -> None:
    if len(shape) == 0 or not -len(shape) <= axis < len(shape):
        raise ValueError(f"{what}: no axis {axis} to shard in an array of shape {shape}")
    size = shape[axis]
    if size % n:
        raise ValueError(
            f"{what}: batch axis {axis} has length {size}, not a multiple of the {n} devices "
            f"of the mesh (shape {shape}); pad it first, e.g. jaxkin.pad_batch(x, {n}), or "
            f"use a batch of {size + (-size) % n}")


def shard_batch(x: Any, mesh: Mesh | None = None, axis: int = 0) -> Any:
    """Place arrays on a mesh, split along their batch axis (pad-free).

    Args:
        x: an array or a pytree of arrays (q, targets, keys...), each with axis `axis` of
            the same length, a multiple of the number of mesh devices.
        mesh: a 1-D mesh (default `batch_mesh()` over all devices).
        axis: the batch axis to split (default the leading one).
    Returns:
        The same pytree as `jax.Array`s with sharding `batch_sharding(mesh, x.ndim, axis)`.
    Raises:
        ValueError: if a batch length is not a multiple of the number of devices (no silent
            padding), or the mesh is not 1-D.
    """
    mesh = batch_mesh() if mesh is None else mesh
    n = mesh.devices.size

    def put(a):
        a = a if isinstance(a, jax.Array) else np.asarray(a)
        _check_divisible(tuple(a.shape), axis, n, "shard_batch")
        return jax.device_put(a, batch_sharding(mesh, a.ndim, axis))

    return jax.tree_util.tree_map(put, x)


def pad_batch(x: Any, multiple: int, axis: int = 0) -> tuple[Any, int]:
    """Pad a batch to a multiple of `multiple` rows by repeating its last row.

    Repeating a real row (not zeros) keeps padded rows valid inputs (inside joint limits,
    unit quaternions), so they compute finite values that the caller then drops.

    Args:
        x: an array or pytree of arrays sharing the length of axis `axis`.
        multiple: e.g. the number of devices, ``mesh.devices.size``.
        axis: the batch axis.
    Returns:
        (padded pytree, number of valid rows); keep ``out[:n_valid]`` of the results.
    """
    if multiple < 1:
        raise ValueError(f"multiple: expected >= 1, got {multiple}")
    leaves = jax.tree_util.tree_leaves(x)
    if not leaves:
        return x, 0
    sizes = {np.shape(a)[axis] for a in leaves}
    if len(sizes) != 1:
        raise ValueError(f"pad_batch: leaves disagree on the length of axis {axis}: {sizes}")
    (size,) = sizes
    if size == 0:
        raise ValueError("pad_batch: cannot pad an empty batch (no row to repeat)")
    extra = (-size) % multiple

    def pad(a):
        if extra == 0:
            return a
        xp = a if isinstance(a, jax.Array) else np.asarray(a)
        last = xp.take(np.array([size - 1]), axis=axis)
        reps = [1] * xp.ndim
        reps[axis] = extra
        tail = jax.numpy.tile(last, reps) if isinstance(a, jax.Array) else np.tile(last, reps)
        cat = jax.numpy.concatenate if isinstance(a, jax.Array) else np.concatenate
        return cat([xp, tail], axis=axis)

    return jax.tree_util.tree_map(pad, x), size


def shard_process_local_batch(x_local: Any, mesh: Mesh | None = None, axis: int = 0) -> Any:
    """One global batch from every process's own rows (multi-process / multi-host).

    Each process passes the rows it owns (the same length in every process, a multiple of
    its number of local devices); the result is a global `jax.Array` whose batch axis is
    the concatenation over processes in process order, sharded over `mesh` (default: all
    devices of all processes), built with `jax.make_array_from_process_local_data`. With
    one process this is `shard_batch`.

    Args:
        x_local: array or pytree of this process's rows.
        mesh: a 1-D mesh over the devices of all processes.
        axis: the batch axis.
    Returns:
        Global arrays of batch length ``len(x_local) * jax.process_count()``.
    """
    mesh = batch_mesh() if mesh is None else mesh
    n_local = sum(1 for d in mesh.devices.flat if d.process_index == jax.process_index())

    def make(a):
        a = np.asarray(a)
        _check_divisible(tuple(a.shape), axis, max(n_local, 1), "shard_process_local_batch")
        global_shape = list(a.shape)
        global_shape[axis] = a.shape[axis] * (mesh.devices.size // max(n_local, 1))
        sharding = batch_sharding(mesh, a.ndim, axis)
        return jax.make_array_from_process_local_data(sharding, a, tuple(global_shape))

    return jax.tree_util.tree_map(make, x_local)
