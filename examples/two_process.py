"""Multi-process (multi-host) FK: two CPU processes on one machine act as two hosts.

Run it with no arguments; it launches itself twice (process ids 0 and 1), which then:

1. call ``jax.distributed.initialize("127.0.0.1:<free port>", num_processes=2, process_id=i)``
   (on real hosts: the coordinator's address, the same in every process);
2. build a 1-D mesh over the devices of *both* processes (`jaxkin.batch_mesh()`: after
   initialisation `jax.devices()` lists every process's devices; here each process has
   `--local-devices` forced CPU devices);
3. make one global batch of configurations with `jaxkin.distributed.shard_process_local_batch`
   (`jax.make_array_from_process_local_data`): each process contributes only its own rows;
4. run jitted FK on the global array: each device computes its own block, nothing is gathered;
5. check every locally held block of the result against FK of the same rows computed on
   this process alone, and check that the output has the input's batch sharding.

Each worker prints one JSON line (prefix ``RESULT``); the launcher prints them, and exits 0 only
if both workers passed. Usage::

    python examples/two_process.py                    # launcher: two processes, loopback
    python examples/two_process.py --batch 64 --robot ur5
    python examples/two_process.py --small            # 8 UR5 configurations (the tests' size)
    python examples/two_process.py --process-id 0 --port 12345   # one worker (by hand)

On real hosts, run the worker part on each host with the same coordinator address, and
its own process id; nothing else changes.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time

NUM_PROCESSES = 2


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--process-id", type=int, default=None, help="run as this worker (0 or 1)")
    p.add_argument("--port", type=int, default=None, help="coordinator port on 127.0.0.1")
    p.add_argument("--local-devices", type=int, default=2, help="CPU devices per process")
    p.add_argument("--batch", type=int, default=16, help="global batch size")
    p.add_argument("--robot", default="panda", help="a bundled robot (jaxkin.robots)")
    p.add_argument("--timeout", type=float, default=240.0, help="launcher timeout, seconds")
    p.add_argument("--small", action="store_true", help="--batch 8 --robot ur5")
    args = p.parse_args(argv)
    if args.small:
        args.batch, args.robot = 8, "ur5"
    return args


def worker(args) -> dict:
    t_start = time.perf_counter()
    # Device count and platform must be set before jax initialises its backends.
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={args.local_devices}")
    os.environ["JAX_PLATFORMS"] = "cpu"
    import jax

    jax.distributed.initialize(f"127.0.0.1:{args.port}", num_processes=NUM_PROCESSES,
                               process_id=args.process_id,
                               initialization_timeout=int(args.timeout))
    import jax.numpy as jnp
    import numpy as np

    import jaxkin
    from jaxkin.distributed import batch_mesh, batch_sharding, shard_process_local_batch

    robot = jaxkin.robots.get(args.robot)
    mesh = batch_mesh()  # every device of every process
    n_dev = mesh.devices.size
    if args.batch % n_dev:
        raise SystemExit(f"--batch {args.batch} is not a multiple of the {n_dev} devices")

    # The global batch is drawn from one seed; process i owns rows [i * b, (i + 1) * b).
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    q_global = rng.uniform(lo, hi, size=(args.batch, robot.num_joints)).astype(np.float32)
    rows = args.batch // NUM_PROCESSES
    own = slice(jax.process_index() * rows, (jax.process_index() + 1) * rows)
    q = shard_process_local_batch(q_global[own], mesh)

    fk = jax.jit(jaxkin.forward_kinematics)
    T = fk(robot, q)  # global (batch, num_links, 4, 4), computed where each block lies

    # Check each block this process holds against FK of the same rows, on one local device.
    local = jax.local_devices()[0]
    max_err = 0.0
    for shard in T.addressable_shards:
        block = shard.index[0]
        ref = fk(robot, jax.device_put(jnp.asarray(q_global[block]), local))
        max_err = max(max_err, float(np.max(np.abs(np.asarray(shard.data) - np.asarray(ref)))))
    same_sharding = T.sharding.is_equivalent_to(batch_sharding(mesh, T.ndim), T.ndim)
    ok = bool(max_err == 0.0 and same_sharding and T.shape[0] == args.batch)
    result = {
        "process_id": jax.process_index(),
        "process_count": jax.process_count(),
        "global_devices": n_dev,
        "local_devices": jax.local_device_count(),
        "global_shape": list(T.shape),
        "local_blocks": len(T.addressable_shards),
        "max_abs_error": max_err,
        "output_batch_sharded": bool(same_sharding),
        "ok": ok,
        "seconds": round(time.perf_counter() - t_start, 2),
    }
    print("RESULT " + json.dumps(result), flush=True)
    jax.distributed.shutdown()
    return result


def launch(args) -> int:
    port = _free_port()
    cmd = [sys.executable, os.path.abspath(__file__), "--port", str(port),
           "--local-devices", str(args.local_devices), "--batch", str(args.batch),
           "--robot", args.robot, "--timeout", str(args.timeout)]
    env = dict(os.environ)
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = repo + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    procs = [subprocess.Popen([*cmd, "--process-id", str(i)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
             for i in range(NUM_PROCESSES)]
    outputs, codes = [], []
    try:
        for p in procs:
            out, _ = p.communicate(timeout=max(1.0, args.timeout - (time.perf_counter() - t0)))
            outputs.append(out)
            codes.append(p.returncode)
    except subprocess.TimeoutExpired:
        for p in procs:
            p.kill()
        print(f"timed out after {args.timeout:.0f} s", file=sys.stderr)
        return 2
    results = []
    for i, (out, code) in enumerate(zip(outputs, codes, strict=True)):
        lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
        if code != 0 or not lines:
            print(f"process {i} failed (exit {code}):\n{out}", file=sys.stderr)
            return 1
        results.append(json.loads(lines[-1][len("RESULT "):]))
        print(lines[-1])
    ok = all(r["ok"] for r in results)
    print(f"two processes, {results[0]['global_devices']} devices, global FK "
          f"{results[0]['global_shape']}: {'OK' if ok else 'FAILED'} "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0 if ok else 1


def main(argv=None) -> int:
    args = _parse(argv)
    if args.process_id is None:
        return launch(args)
    if args.port is None:
        raise SystemExit("--port is required with --process-id")
    return 0 if worker(args)["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
