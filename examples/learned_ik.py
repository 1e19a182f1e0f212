"""Learned IK: an MLP maps Panda end-effector poses to joint angles, trained through FK.

The network never sees a joint-angle label. Its loss is the pose error of its own answer,
pushed through jaxkin's differentiable forward kinematics:

    q = net(T_target),   loss = w_p^2 |p(q) - p_target|^2 + |so3.log(R(q)^T R_target)|^2,

so gradients flow from the pose residual, through `jaxkin.link_pose`, into the weights. For a
redundant arm (7 joints, 6 pose constraints) that is what makes the problem well posed: the
net may settle on any of the joint configurations that reach a pose, and no label picks one.

Setup: configurations are drawn uniformly in a box of +-`--spread` rad around the Panda's
ready pose (inside the joint limits), and their tool-centre poses are the training and
held-out targets. The input is the target position (normalised) and the first two columns of
its rotation matrix (a continuous 6-D rotation encoding); the output is
``q = q_center + spread * tanh(net(x))``, so the answer stays inside the sampling box and the
untrained net (small last layer) starts near the centre pose. The MLP is plain JAX (a list of
(W, b) pairs), trained with optax Adam and a cosine learning-rate decay, all steps inside one
jitted `lax.scan`.

Run ``python examples/learned_ik.py`` (about a minute on a laptop CPU; ``--small`` for a few
seconds). It prints the median position and rotation errors on held-out targets before and
after training. CPU only, no network.
"""

from __future__ import annotations

import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

import jaxkin
from jaxkin.lie import so3

# The Panda's "ready" pose (franka_ros / MoveIt default).
Q_READY = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
POSITION_WEIGHT = 10.0  # 1 cm of position error costs as much as 0.1 rad of rotation


def sample_box(rng, center, spread, lower, upper, n):
    """n configurations uniform in center +- spread, clipped to the joint limits (numpy)."""
    u = rng.uniform(-1.0, 1.0, size=(n, center.shape[0]))
    return np.clip(center + spread * u, lower, upper)


def features(T, p_mean, p_scale):
    """Network input: normalised position and the first two rotation columns, (..., 9)."""
    p = (T[..., :3, 3] - p_mean) / p_scale
    r6 = jnp.concatenate([T[..., :3, 0], T[..., :3, 1]], axis=-1)
    return jnp.concatenate([p, r6], axis=-1)


def init_mlp(rng, sizes, dtype, last_scale=1e-2):
    """[(W, b), ...] with LeCun-normal weights; the last layer scaled down (output ~ 0)."""
    params = []
    for i, (m, n) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        scale = (last_scale if i == len(sizes) - 2 else 1.0) / math.sqrt(m)
        W = scale * rng.normal(size=(m, n))
        params.append((jnp.asarray(W, dtype), jnp.zeros((n,), dtype)))
    return params


def mlp(params, x):
    for W, b in params[:-1]:
        x = jax.nn.gelu(x @ W + b)
    W, b = params[-1]
    return x @ W + b


def pose_errors(robot, link, q, T_target):
    """Position (m) and rotation (rad) error of FK(q) against the targets, per sample."""
    T = jaxkin.link_pose(robot, q, link)
    e_pos = jnp.linalg.norm(T[..., :3, 3] - T_target[..., :3, 3], axis=-1)
    e_rot = jnp.linalg.norm(
        so3.log(jnp.swapaxes(T[..., :3, :3], -1, -2) @ T_target[..., :3, :3]), axis=-1
    )
    return e_pos, e_rot


def make_model(robot, link, center, spread, p_mean, p_scale):
    """The pose -> q map and the FK-through loss, closed over the fixed setup."""

    def predict(params, T_target):
        return center + spread * jnp.tanh(mlp(params, features(T_target, p_mean, p_scale)))

    def loss(params, T_target):
        T = jaxkin.link_pose(robot, predict(params, T_target), link)
        d_pos = T[..., :3, 3] - T_target[..., :3, 3]
        d_rot = so3.log(jnp.swapaxes(T[..., :3, :3], -1, -2) @ T_target[..., :3, :3])
        per_sample = POSITION_WEIGHT**2 * jnp.sum(d_pos * d_pos, -1) + jnp.sum(d_rot * d_rot, -1)
        return jnp.mean(per_sample)

    return predict, loss


def train(loss, params, T_train, key, *, steps, batch, lr):
    """Adam with cosine decay on random minibatches, all steps in one `lax.scan`."""
    schedule = optax.cosine_decay_schedule(lr, steps, alpha=0.05)
    opt = optax.adam(schedule)

    def step(carry, k):
        params, state = carry
        idx = jax.random.randint(k, (batch,), 0, T_train.shape[0])
        value, grads = jax.value_and_grad(loss)(params, T_train[idx])
        updates, state = opt.update(grads, state, params)
        return (optax.apply_updates(params, updates), state), value

    (params, _), losses = jax.lax.scan(step, (params, opt.init(params)),
                                       jax.random.split(key, steps))
    return params, losses


def main(argv=None) -> dict:
    """Run the example; returns the summary it prints (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="Adam steps")
    parser.add_argument("--batch", type=int, default=256, help="minibatch size")
    parser.add_argument("--width", type=int, default=256, help="hidden units per layer")
    parser.add_argument("--depth", type=int, default=3, help="hidden layers")
    parser.add_argument("--lr", type=float, default=3e-3, help="peak learning rate")
    parser.add_argument("--spread", type=float, default=0.5,
                        help="half-width (rad) of the joint box around the ready pose")
    parser.add_argument("--train", type=int, default=20000, help="training poses")
    parser.add_argument("--test", type=int, default=2000, help="held-out poses")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--small", action="store_true",
                        help="a few seconds: 400 steps, width 64, depth 2, batch 128, 2000 poses")
    args = parser.parse_args(argv)
    if args.small:
        args.steps, args.width, args.depth, args.train, args.test = 400, 64, 2, 2000, 500
        args.batch = 128
    if args.steps < 1 or args.batch < 1 or args.width < 1 or args.depth < 1:
        parser.error("--steps, --batch, --width and --depth must be positive")

    dtype = jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32
    robot = jaxkin.robots.panda(dtype=dtype)
    link = jaxkin.robots.end_effector(robot)
    center = np.asarray(Q_READY)
    rng = np.random.default_rng(args.seed)  # host-side data and initial weights
    lower, upper = np.asarray(robot.lower), np.asarray(robot.upper)
    q_all = sample_box(rng, center, args.spread, lower, upper, args.train + args.test)
    T_all = np.asarray(jax.jit(lambda q: jaxkin.link_pose(robot, q, link))(
        jnp.asarray(q_all, dtype)))
    T_train, T_test = jnp.asarray(T_all[: args.train]), jnp.asarray(T_all[args.train:])
    p_mean = jnp.asarray(T_all[: args.train, :3, 3].mean(axis=0), dtype)
    p_scale = jnp.asarray(T_all[: args.train, :3, 3].std(axis=0), dtype)

    predict, loss = make_model(robot, link, jnp.asarray(center, dtype),
                               jnp.asarray(args.spread, dtype), p_mean, p_scale)
    sizes = [9, *([args.width] * args.depth), robot.num_joints]
    params = init_mlp(rng, sizes, dtype)
    k_batches = jax.random.PRNGKey(args.seed)

    evaluate = jax.jit(lambda params: pose_errors(robot, link, predict(params, T_test), T_test))
    e_pos0, e_rot0 = (np.asarray(e) for e in evaluate(params))

    run = jax.jit(train, static_argnames=("loss", "steps", "batch", "lr"))
    t0 = time.perf_counter()
    # optax's Adam raises its int32 step count to a float power; allow that promotion even
    # where the caller runs JAX with strict dtype promotion (as jaxkin's test suite does).
    with jax.numpy_dtype_promotion("standard"):
        params, losses = jax.block_until_ready(
            run(loss, params, T_train, k_batches, steps=args.steps, batch=args.batch,
                lr=args.lr)
        )
    seconds = time.perf_counter() - t0
    e_pos, e_rot = (np.asarray(e) for e in evaluate(params))
    losses = np.asarray(losses)

    summary = {
        "dtype": str(jnp.dtype(dtype)),
        "steps": args.steps,
        "init_median_position_error": float(np.median(e_pos0)),
        "init_median_rotation_error": float(np.median(e_rot0)),
        "median_position_error": float(np.median(e_pos)),
        "median_rotation_error": float(np.median(e_rot)),
        "p90_position_error": float(np.percentile(e_pos, 90)),
        "first_loss": float(losses[: max(1, args.steps // 20)].mean()),
        "last_loss": float(losses[-max(1, args.steps // 20):].mean()),
        "all_finite": bool(np.isfinite(losses).all()),
        "seconds": seconds,
    }
    print(f"Learned IK for the Panda ({link}): MLP {sizes}, {args.steps} Adam steps on "
          f"{args.train} poses, loss through FK ({summary['dtype']}, {seconds:.1f} s incl. "
          f"compile)")
    print(f"held-out targets: {args.test}, joints within +-{args.spread} rad of the ready pose")
    print("                      position (median / p90)     rotation (median)")
    print(f"untrained net         {summary['init_median_position_error'] * 1e3:8.2f} mm"
          f"{np.percentile(e_pos0, 90) * 1e3:10.2f} mm"
          f"{summary['init_median_rotation_error']:16.4f} rad")
    print(f"trained net           {summary['median_position_error'] * 1e3:8.2f} mm"
          f"{summary['p90_position_error'] * 1e3:10.2f} mm"
          f"{summary['median_rotation_error']:16.4f} rad")
    print(f"training loss         {summary['first_loss']:.4g} -> {summary['last_loss']:.4g}")
    return summary


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    main()
