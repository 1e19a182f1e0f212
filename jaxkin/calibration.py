"""Kinematic calibration: identification Jacobian, identifiability, pose selection, LM.

The parameters are a `ParameterMap` (`jaxkin.kinematics.parameters`): a mask over the Robot
pytree (joint offsets, joint placements as 6-parameter twist perturbations, DH parameters of
standard-DH joints, base and tool transforms), x = 0 being the nominal model. A calibration
engineer's workflow:

1. ``params = parameter_map(robot, base=True, tool=True)``;
2. ``J = identification_jacobian(params, robot, q, link, measure="pose")``, (N, m, P) for N
   measurement configurations (m = 6 for poses, 3 for positions), weighted by the
   measurement noise;
3. ``info = identifiability(J, params)``: numerical rank, the unidentifiable parameter
   combinations (null space of J, named: ``"base.tz - joint1.placement.tz"``), the condition
   number and the observability indices O1-O5;
4. ``idx = select_poses(...)``: a greedy choice of measurement configurations from a
   candidate set that maximises an observability index;
5. ``result = calibrate(params, robot, q, measured, link, sigma=...)``: Levenberg-Marquardt
   on the weighted residuals in the identifiable subspace, with the residual, the chi-square
   cost and the parameter covariance at the solution.

Residuals. For pose measurements T_k, r_k = W log(T(q_k; x)^-1 T_k) (body frame of the
measured frame, (omega, v)); for positions r_k = W (p_k - p(q_k; x)). W = diag(1/sigma) whitens
the measurement noise, so at the solution the cost |r|^2 is chi-square distributed with
N m - rank degrees of freedom, and the covariance of the estimate is (J_w^T J_w)^-1 in the
identifiable subspace (J_w the whitened Jacobian; Hollerbach, Khalil & Gautier 2016, 6.2).

Identifiability. Columns of J are scaled to unit norm first (parameters have mixed units,
rad and m; Hollerbach & Wampler 1996), then J D^-1 = U S V^T. Singular values below
``rtol`` times the largest mark unidentifiable directions; their span in physical units,
D^-1 V_null, is reported as `Identifiability.null_space`, and in reduced row-echelon form as
named combinations, each led by one dependent parameter (`Identifiability.dependent`): a set
that can be dropped to leave a minimal identifiable set. `calibrate` moves x only within
x0 + span(D^-1 V_identifiable) (computed at x0), so the unidentifiable combinations stay at
their nominal values.

Observability indices of the scaled Jacobian restricted to the identifiable subspace, with
singular values s_1 >= ... >= s_L (L = rank) and m rows:

* O1 = (s_1 s_2 ... s_L)^(1/L) / sqrt(m)  (Borm & Menq 1991; D-optimality),
* O2 = s_L / s_1, the inverse condition number (Driels & Pathre 1990),
* O3 = s_L, the minimum singular value (Nahvi, Hollerbach & Hayward 1994; E-optimality),
* O4 = s_L^2 / s_1, the noise amplification index (Nahvi & Hollerbach 1996),
* O5 = 1 / (1/s_1 + ... + 1/s_L)  (Sun & Hollerbach 2008, related to A-optimality).

References:
    J.-H. Borm, C.-H. Menq, "Determination of optimal measurement configurations for robot
    calibration based on observability measure", Int. J. Robotics Research 10(1):51-63, 1991.
    M. R. Driels, U. S. Pathre, "Significance of observation strategy on the design of robot
    calibration experiments", J. Robotic Systems 7(2):197-223, 1990.
    A. Nahvi, J. M. Hollerbach, V. Hayward, "Calibration of a parallel robot using multiple
    kinematic closed loops", ICRA 1994.
    A. Nahvi, J. M. Hollerbach, "The noise amplification index for optimal pose selection in
    robot calibration", ICRA 1996.
    Y. Sun, J. M. Hollerbach, "Observability index selection for robot calibration", ICRA 2008.
    J. M. Hollerbach, C. W. Wampler, "The calibration index and taxonomy for robot kinematic
    calibration methods", Int. J. Robotics Research 15(6):573-591, 1996.
    J. M. Hollerbach, W. Khalil, M. Gautier, "Model identification", Springer Handbook of
    Robotics (2016), ch. 6.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxkin.kinematics.parameters import (
    ParameterMap,
    measurement_pose,
    parameter_jacobian,
    parameter_map,
)
from jaxkin.lie import se3
from jaxkin.model.robot import Robot

__all__ = [
    "ParameterMap",
    "parameter_map",
    "identification_jacobian",
    "Identifiability",
    "identifiability",
    "observability_indices",
    "INDICES",
    "select_poses",
    "CalibrationResult",
    "calibrate",
]

INDICES = ("O1", "O2", "O3", "O4", "O5")


def _weights(measure: str, sigma, dtype) -> np.ndarray:
    """Per-row weights 1/sigma (6,) or (3,)."""
    m = 6 if measure == "pose" else 3
    if sigma is None:
        return np.ones(m)
    s = np.asarray(sigma, np.float64).reshape(-1)
    if measure == "pose" and s.size == 2:
        s = np.repeat(s, 3)  # (sigma_rot, sigma_pos)
    s = np.broadcast_to(s, (m,)) if s.size in (1, m) else None
    if s is None or not np.all(s > 0):
        want = "(sigma_rot, sigma_pos), 6 values" if measure == "pose" else "1 or 3 values"
        raise ValueError(f"sigma: expected positive {want} for {measure!r} measurements, got "
                         f"{sigma}")
    return 1.0 / s


def identification_jacobian(
    params: ParameterMap, robot: Robot, q, link: str | int, x=None, *, measure: str = "pose",
    sigma=None, T_world_base=None, T_link_tool=None,
) -> jax.Array:
    """Identification Jacobian of the measurements with respect to the parameters, batched.

    Rows are the body twist (omega, v) of the measured frame ("pose") or the world position
    ("position") per unit parameter change (`jaxkin.kinematics.parameters.parameter_jacobian`),
    divided by the measurement noise `sigma` so that rows are whitened.

    Args:
        params: the `ParameterMap`.
        robot: the nominal robot.
        q: (..., num_joints) measurement configurations.
        link: the measured link.
        x: (P,) parameters at which to linearise (default 0, the nominal model).
        measure: "pose" or "position".
        sigma: noise standard deviations: (sigma_rot, sigma_pos) or 6 values for poses, 1 or
            3 values for positions (default 1: unweighted).
        T_world_base, T_link_tool: nominal base and tool transforms (default I).
    Returns:
        (..., m, P) with m = 6 or 3.
    """
    dtype = robot.dtype
    x = jnp.zeros(params.size, dtype) if x is None else jnp.asarray(x, dtype)
    frames = [None if T is None else jnp.asarray(T, dtype) for T in (T_world_base, T_link_tool)]
    J = _jacobian_jit(params, robot, robot.check_q(q), x, *frames, link=link, measure=measure)
    w = jnp.asarray(_weights(measure, sigma, dtype), dtype)
    return J * w[:, None]


@functools.partial(jax.jit, static_argnames=("params", "link", "measure"))
def _jacobian_jit(params, robot, q, x, T_world_base, T_link_tool, *, link, measure):
    return parameter_jacobian(params, robot, q, link, x, measure=measure,
                              T_world_base=T_world_base, T_link_tool=T_link_tool)


def _stack(J) -> np.ndarray:
    J = np.asarray(J, np.float64)
    if J.ndim < 2:
        raise ValueError(f"J: expected (..., m, P), got shape {J.shape}")
    return J.reshape(-1, J.shape[-1])


def _indices_from_singular_values(s: np.ndarray, m: int) -> dict[str, float]:
    s = np.asarray(s, np.float64)
    if s.size == 0 or s[-1] <= 0:
        return dict.fromkeys(INDICES, 0.0)
    L = s.size
    return {
        "O1": float(np.exp(np.sum(np.log(s)) / L) / np.sqrt(m)),
        "O2": float(s[-1] / s[0]),
        "O3": float(s[-1]),
        "O4": float(s[-1] ** 2 / s[0]),
        "O5": float(1.0 / np.sum(1.0 / s)),
    }


def observability_indices(J, *, rank: int | None = None) -> dict[str, float]:
    """Observability indices O1-O5 of an identification Jacobian (module docstring).

    Computed from the first `rank` singular values of the stacked J as given (scale its
    columns first for mixed units, as `identifiability` does).

    Args:
        J: (..., m, P) Jacobian (stacked over the leading axes).
        rank: number of singular values to use (default: all P; 0 indices if J is
            rank-deficient).
    Returns:
        {"O1": ..., "O5": ...}.
    """
    Js = _stack(J)
    s = np.linalg.svd(Js, compute_uv=False)
    r = min(Js.shape) if rank is None else int(rank)
    return _indices_from_singular_values(s[:r], Js.shape[0])


class Identifiability(NamedTuple):
    """What a set of measurements can identify (`identifiability`; host numpy, float64).

    Attributes:
        rank: numerical rank of the (column-scaled) identification Jacobian.
        singular_values: (min(M, P),) singular values of J D^-1, descending.
        condition: s_1 / s_rank (condition number of the identifiable part).
        column_scale: (P,) the column norms D used for scaling.
        identifiable_basis: (P, rank) directions in x (physical units) that `calibrate` moves.
        null_space: (P, P - rank) unit directions dx with J dx = 0 (physical units).
        combinations: (P - rank,) the null space in reduced row-echelon form, as strings.
        dependent: (P - rank,) names of the leading parameter of each combination.
        observability: {"O1": ..., "O5": ...} on the identifiable part.
        names: (P,) parameter names.
    """

    rank: int
    singular_values: np.ndarray
    condition: float
    column_scale: np.ndarray
    identifiable_basis: np.ndarray
    null_space: np.ndarray
    combinations: tuple[str, ...]
    dependent: tuple[str, ...]
    observability: dict
    names: tuple[str, ...]


def _rref(A: np.ndarray, tol: float) -> tuple[np.ndarray, list[int]]:
    """Reduced row-echelon form (Gauss-Jordan, partial pivoting) and the pivot columns."""
    A = A.copy()
    rows, cols = A.shape
    pivots: list[int] = []
    r = 0
    for c in range(cols):
        if r == rows:
            break
        p = r + int(np.argmax(np.abs(A[r:, c])))
        if abs(A[p, c]) <= tol:
            continue
        A[[r, p]] = A[[p, r]]
        A[r] /= A[r, c]
        for k in range(rows):
            if k != r:
                A[k] -= A[k, c] * A[r]
        pivots.append(c)
        r += 1
    return A[:r], pivots


def _format(row: np.ndarray, names, tol: float) -> str:
    terms = []
    for k in np.flatnonzero(np.abs(row) > tol):
        c = row[k]
        sign = "-" if c < 0 else "+"
        mag = "" if abs(abs(c) - 1) < 1e-9 else f"{abs(c):.4g}*"
        terms.append(f"{sign} {mag}{names[k]}")
    s = " ".join(terms)
    return s[2:] if s.startswith("+ ") else "-" + s[2:]


def identifiability(J, params: ParameterMap | None = None, *, rtol: float | None = None
                    ) -> Identifiability:
    """Rank, unidentifiable combinations, condition number and O1-O5 of an identification J.

    Args:
        J: (..., m, P) whitened identification Jacobian (`identification_jacobian`).
        params: the `ParameterMap`, for names (default: "p0", "p1", ...).
        rtol: relative singular-value threshold of the rank (default sqrt(eps) of J's dtype).
    Returns:
        `Identifiability`.
    """
    dtype = jnp.asarray(J).dtype if not isinstance(J, np.ndarray) else J.dtype
    Js = _stack(J)
    M, P = Js.shape
    names = params.names if params is not None else tuple(f"p{k}" for k in range(P))
    if len(names) != P:
        raise ValueError(f"J: {P} columns for {len(names)} parameters")
    rtol = float(np.finfo(dtype).eps) ** 0.5 if rtol is None else float(rtol)
    D = np.linalg.norm(Js, axis=0)
    D = np.where(D > 0, D, 1.0)
    _, s, Vt = np.linalg.svd(Js / D, full_matrices=True)
    r = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0
    V = Vt.T
    basis = V[:, :r] / D[:, None]
    null = V[:, r:] / D[:, None]
    null = null / np.maximum(np.linalg.norm(null, axis=0), 1e-300)
    combos: tuple[str, ...] = ()
    dependent: tuple[str, ...] = ()
    if P - r:
        R, piv = _rref(null.T, 1e-9)
        combos = tuple(_format(row, names, 1e-6) for row in R)
        dependent = tuple(names[c] for c in piv)
    obs = _indices_from_singular_values(s[:r], M)
    cond = float(s[0] / s[r - 1]) if r else float("inf")
    return Identifiability(r, s, cond, D, basis, null, combos, dependent, obs, tuple(names))


def select_poses(
    params: ParameterMap, robot: Robot, q_candidates, link: str | int, num: int, *,
    index: str = "O1", measure: str = "pose", sigma=None, T_world_base=None,
    T_link_tool=None, rtol: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy choice of `num` measurement configurations maximising an observability index.

    The identifiable subspace and column scaling come from all candidates; each step adds the
    candidate that maximises the index of the information matrix A = sum_k G_k^T G_k of the
    chosen set (G_k the candidate's scaled Jacobian restricted to the identifiable subspace;
    the singular values are sqrt(eig(A))). Until the chosen rows can reach full rank the
    regularised log det(A + eps I) (D-optimality, i.e. O1) ranks the candidates instead.
    Greedy addition is the first stage of Sun & Hollerbach's (2008) pose-selection
    algorithms; it does not exchange poses afterwards.

    Args:
        params, robot, link, measure, sigma, T_world_base, T_link_tool: as for
            `identification_jacobian`.
        q_candidates: (C, num_joints) candidate configurations.
        num: how many to choose (<= C).
        index: "O1" ... "O5".
        rtol: rank threshold as for `identifiability`.
    Returns:
        (indices (num,) into q_candidates in the order chosen, index value after each step).
    """
    if index not in INDICES:
        raise ValueError(f"index: expected one of {INDICES}, got {index!r}")
    q_candidates = robot.check_q(q_candidates)
    if q_candidates.ndim != 2 or not 1 <= num <= q_candidates.shape[0]:
        raise ValueError(f"q_candidates: expected (C, n) with C >= num = {num}, got "
                         f"{tuple(q_candidates.shape)}")
    J = np.asarray(identification_jacobian(params, robot, q_candidates, link, measure=measure,
                                           sigma=sigma, T_world_base=T_world_base,
                                           T_link_tool=T_link_tool), np.float64)
    info = identifiability(J, params, rtol=rtol)
    r = info.rank
    # Scaled Jacobian in an orthonormal basis of the identifiable subspace (in scaled units).
    V = info.identifiable_basis * info.column_scale[:, None]
    G = np.einsum("cmp,pr->cmr", J / info.column_scale, V)  # (C, m, r)
    info_c = np.einsum("cmr,cms->crs", G, G)  # per-candidate information
    m = J.shape[1]
    A = np.zeros((r, r))
    chosen: list[int] = []
    values: list[float] = []
    eps = 1e-9 * float(np.trace(info_c.sum(0))) / max(r, 1)
    avail = np.ones(len(G), bool)
    for k in range(num):
        ev = np.linalg.eigvalsh(A[None] + info_c)  # (C, r) ascending
        if (k + 1) * m < r:
            score = np.sum(np.log(np.maximum(ev, 0) + eps), axis=-1)
        else:
            sv = np.sqrt(np.maximum(ev[:, ::-1], 0))
            score = np.array([_indices_from_singular_values(row, (k + 1) * m)[index]
                              for row in sv])
        score = np.where(avail, score, -np.inf)
        c = int(np.argmax(score))
        chosen.append(c)
        avail[c] = False
        A = A + info_c[c]
        sv = np.sqrt(np.maximum(np.linalg.eigvalsh(A)[::-1], 0))
        values.append(_indices_from_singular_values(sv, (k + 1) * m)[index])
    return np.asarray(chosen, np.int64), np.asarray(values)


class CalibrationResult(NamedTuple):
    """Result of `calibrate` (host numpy float64 except `robot`).

    Attributes:
        x: (P,) identified parameters (0 = nominal).
        robot: the calibrated `Robot` (joint-level parameters applied).
        T_world_base, T_link_tool: (4, 4) calibrated base and tool transforms.
        residual: (N, m) whitened residuals at the solution.
        cost: |residual|^2; chi-square with `dof` degrees of freedom when sigma is right.
        dof: N m - rank.
        covariance: (P, P) covariance of x (zero along the unidentifiable directions); from
            the given sigma, or scaled by cost / dof when sigma is None.
        std: (P,) sqrt(diag(covariance)).
        identifiability: `Identifiability` at the start point.
        costs: cost after each iteration (the first is the start).
        converged: whether the relative cost decrease fell below 1e-12 (or the step to 0).
    """

    x: np.ndarray
    robot: Robot
    T_world_base: np.ndarray
    T_link_tool: np.ndarray
    residual: np.ndarray
    cost: float
    dof: int
    covariance: np.ndarray
    std: np.ndarray
    identifiability: Identifiability
    costs: np.ndarray
    converged: bool


@functools.partial(jax.jit, static_argnames=("params", "link"))
def _pose_jit(params, robot, x, q, T_world_base, T_link_tool, *, link):
    return measurement_pose(params, robot, x, q, link, T_world_base=T_world_base,
                            T_link_tool=T_link_tool)


_log = jax.jit(se3.log)


def _inv(T: np.ndarray) -> np.ndarray:
    R, p = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    out[..., :3, :3] = np.swapaxes(R, -1, -2)
    out[..., :3, 3] = -np.einsum("...ji,...j->...i", R, p)
    out[..., 3, 3] = 1.0
    return out


def _ad(xi: np.ndarray) -> np.ndarray:
    """ad(xi) (..., 6, 6) of twists (omega, v): [[w^, 0], [v^, w^]] (host numpy)."""

    def hat(v):
        z = np.zeros(v.shape[:-1])
        return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                         np.stack([v[..., 2], z, -v[..., 0]], -1),
                         np.stack([-v[..., 1], v[..., 0], z], -1)], -2)

    W, V = hat(xi[..., :3]), hat(xi[..., 3:])
    top = np.concatenate([W, np.zeros_like(W)], -1)
    return np.concatenate([top, np.concatenate([V, W], -1)], -2)


def calibrate(
    params: ParameterMap, robot: Robot, q, measured, link: str | int, *,
    measure: str = "pose", sigma=None, x0=None, iterations: int = 30, damping: float = 1e-3,
    T_world_base=None, T_link_tool=None, rtol: float | None = None,
) -> CalibrationResult:
    """Identify the parameters from measurements by Levenberg-Marquardt (module docstring).

    The poses and the identification Jacobian of all N measurements come from jitted calls
    (batched over the configurations; the Jacobian's compiled program is shared with
    `identification_jacobian` and `select_poses`); the residuals and the small normal
    equations are formed on the host in float64 with Marquardt's diagonal damping, in the
    identifiable subspace found at x0. For poses the residual's Jacobian uses
    Jl(r)^-1 = I - ad(r)/2, exact to O(|r|^2) (the residuals are at the noise level).

    Args:
        params: the `ParameterMap`.
        robot: the nominal robot.
        q: (N, num_joints) measurement configurations.
        measured: (N, 4, 4) measured poses of the tool frame ("pose") or (N, 3) positions.
        link: the measured link.
        measure: "pose" or "position".
        sigma: noise standard deviations (see `identification_jacobian`); None: unit weights,
            and the covariance is scaled by the residual variance cost / dof.
        x0: (P,) start (default 0).
        iterations: maximum LM iterations.
        damping: initial Marquardt parameter.
        T_world_base, T_link_tool: nominal base and tool transforms (default I).
        rtol: rank threshold as for `identifiability`.
    Returns:
        `CalibrationResult`.
    """
    if measure not in ("pose", "position"):
        raise ValueError(f"measure: expected 'pose' or 'position', got {measure!r}")
    dtype = robot.dtype
    q = robot.check_q(q)
    measured = jnp.asarray(measured, dtype)
    tail = (4, 4) if measure == "pose" else (3,)
    if q.ndim != 2 or measured.shape != (q.shape[0], *tail):
        raise ValueError(f"measured: expected {(q.shape[0], *tail)} for {q.shape[0]} "
                         f"configurations and {measure!r} measurements, got "
                         f"{tuple(measured.shape)}")
    w = _weights(measure, sigma, dtype)
    Tb_, Tt_ = (None if T is None else jnp.asarray(T, dtype) for T in (T_world_base, T_link_tool))
    meas = np.asarray(measured, np.float64)

    def evaluate(xv):
        xj = jnp.asarray(xv, dtype)
        T = np.asarray(_pose_jit(params, robot, xj, q, Tb_, Tt_, link=link), np.float64)
        J = np.asarray(_jacobian_jit(params, robot, q, xj, Tb_, Tt_, link=link, measure=measure),
                       np.float64)
        if measure == "pose":
            r = np.asarray(_log(jnp.asarray(_inv(T) @ meas)), np.float64)
            # log(exp(-J dx) exp(r)) = r - Jl(r)^-1 J dx, Jl^-1 = I - ad(r)/2 + O(r^2).
            Jr = -(np.eye(6) - 0.5 * _ad(r)) @ J
        else:
            r = meas - T[..., :3, 3]
            Jr = -J
        return r * w, Jr * w[:, None]

    P = params.size
    x = np.zeros(P) if x0 is None else np.asarray(x0, np.float64).reshape(P)
    r, J = evaluate(x)
    rtol = float(jnp.finfo(dtype).eps) ** 0.5 if rtol is None else rtol  # the robot's dtype
    info = identifiability(-J, params, rtol=rtol)
    B = info.identifiable_basis  # x = x0 + B z
    rk = info.rank
    lam = damping
    costs = [float(np.sum(r * r))]
    converged = False
    for _ in range(int(iterations)):
        Jz = J.reshape(-1, P) @ B
        A, g = Jz.T @ Jz, Jz.T @ r.reshape(-1)
        step = np.linalg.solve(A + lam * np.diag(np.diag(A)) + 1e-300 * np.eye(rk), -g)
        r_new, J_new = evaluate(x + B @ step)
        c_new = float(np.sum(r_new * r_new))
        if c_new < costs[-1]:
            x, r, J = x + B @ step, r_new, J_new
            lam = max(lam * 0.3, 1e-12)
            decrease = costs[-1] - c_new
            costs.append(c_new)
            if decrease <= 1e-12 * c_new:
                converged = True
                break
        else:
            lam = lam * 10.0
            costs.append(costs[-1])
            if lam > 1e12:
                converged = True
                break
    Jz = J.reshape(-1, P) @ B
    cov_z = np.linalg.inv(Jz.T @ Jz)
    dof = int(r.size - rk)
    cost = float(np.sum(r * r))
    if sigma is None:
        cov_z = cov_z * (cost / max(dof, 1))
    cov = B @ cov_z @ B.T
    xj = jnp.asarray(x, dtype)
    dB, dT = params.base_tool(xj, dtype)
    eye = np.eye(4)
    Tb = eye if T_world_base is None else np.asarray(T_world_base, np.float64)
    Tt = eye if T_link_tool is None else np.asarray(T_link_tool, np.float64)
    return CalibrationResult(
        x=x, robot=params.apply(robot, xj),
        T_world_base=Tb @ np.asarray(dB, np.float64), T_link_tool=Tt @ np.asarray(dT, np.float64),
        residual=r, cost=cost, dof=dof, covariance=cov, std=np.sqrt(np.maximum(np.diag(cov), 0)),
        identifiability=info, costs=np.asarray(costs), converged=converged,
    )
