"""`IKResult`, what `solve_ik` and `solve_ik_path` return, and its status codes."""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

__all__ = ["IKResult", "SINGULAR_RATIO", "STATUS"]

STATUS = ("converged", "converged_singular", "unreachable", "singular", "max_iters")
"""Names of the `IKResult.status` codes, by code:

* 0 "converged": within the tolerances and the limits;
* 1 "converged_singular": converged, at a configuration where the task Jacobian (over the
  solved-for joints) is singular: smallest singular value below `SINGULAR_RATIO` times the
  largest;
* 2 "unreachable": not converged, and provably so: the target position is farther from the
  origin of the chain's first moving joint than the chain's reach bound (`IKResult.reach`);
* 3 "singular": not converged, stuck at a singular configuration (a stretched or folded arm
  pulling towards the target);
* 4 "max_iters": not converged within the iteration budget for another reason (a local
  minimum, joint limits in the way, too few iterations).
"""
SINGULAR_RATIO = 1e-3
"""sigma_min / sigma_max of the weighted task Jacobian (over the solved-for joints and the
weighted axes) below which a configuration is singular (estimated within a factor of the
task's size, see `_singular`)."""


class IKResult(NamedTuple):
    """Result of `solve_ik` and `solve_ik_path` (a pytree).

    Attributes:
        q: (..., num_joints) solution, always within the joint limits (continuous joints
            wrapped to (-pi, pi]); the best configuration found where not successful. Joints
            held by `active=` are exactly their `q0` values.
        success: (...) bool, every target link within `pos_tol` and `rot_tol` (over the axes
            with non-zero weight), by a test that leaves room for the working dtype's rounding
            (in float32 about 5e-7 m of the default 1e-6 m on a 7-DOF arm;
            `jaxkin.ik.problem.certified_tolerances`), so that a success is one by exact
            arithmetic too.
        position_error: (...) metres, or (..., L) for a list of links: |p - p_target| over the
            weighted axes, measured by FK of the returned q.
        rotation_error: (...) or (..., L) radians: the angle of R_target^T R over the weighted
            axes.
        iterations: (...) int32, loop iterations the kept seed took (including re-seeds).
        status: (...) int32 code saying why: an index into `STATUS` ("converged",
            "converged_singular", "unreachable", "singular", "max_iters"); `reasons()` gives
            the names and `describe()` a sentence.
        residual: (..., 6) or (..., L, 6) the remaining error [rotation vector; position] in
            each target's frame at q (unweighted, always finite).
        target_distance: (...) or (..., L) metres from the origin of the link's first moving
            joint (fixed in the world) to the target position.
        reach: (...) or (..., L) metres, an upper bound on that distance over all
            configurations within the limits (placement lengths and prismatic travels summed
            along the chain; inf where a joint's motion is unbounded).
    """

    q: jax.Array
    success: jax.Array
    position_error: jax.Array
    rotation_error: jax.Array
    iterations: jax.Array
    status: jax.Array | None = None
    residual: jax.Array | None = None
    target_distance: jax.Array | None = None
    reach: jax.Array | None = None

    def reasons(self) -> np.ndarray:
        """The status names, a NumPy array of str of the batch shape (host side)."""
        names = np.asarray(STATUS, dtype=object)[np.asarray(self.status)]
        return np.asarray(names, dtype=object)  # 0-d arrays too, not a bare str

    def describe(self, index=()) -> str:
        """One sentence on one element (by batch index), e.g. "unreachable: target 4.10 m
        from the first joint, reach at most 1.09 m" (host side)."""
        index = index if isinstance(index, tuple) else (index,)
        code = int(np.asarray(self.status)[index])
        pos = np.atleast_1d(np.asarray(self.position_error)[index])
        rot = np.atleast_1d(np.asarray(self.rotation_error)[index])
        dist = np.atleast_1d(np.asarray(self.target_distance)[index])
        reach = np.atleast_1d(np.asarray(self.reach)[index])
        it = int(np.asarray(self.iterations)[index])
        errs = f"position error {pos.max():.2e} m, rotation error {rot.max():.2e} rad"
        if code == 0:
            return f"converged in {it} iterations ({errs})"
        if code == 1:
            return (f"converged in {it} iterations ({errs}) to a singular configuration: "
                    "the Jacobian loses rank there")
        if code == 2:
            k = int(np.argmax(dist - reach))
            return (f"unreachable: target {dist[k]:.2f} m from the first moving joint, reach "
                    f"at most {reach[k]:.2f} m (best: {errs})")
        if code == 3:
            return (f"not converged: stuck at a singular configuration after {it} iterations "
                    f"({errs})")
        return (f"not converged in {it} iterations ({errs}); a local minimum or joint limits "
                "in the way: try more restarts or max_iters")
