"""3-vectors, 3x3 matrices and rigid motions as tuples of same-shape arrays (structure of arrays).

The kinematics kernel keeps every pose as twelve separate arrays of shape (B,) (or 0-d
constants) instead of one (B, 3, 4) array: each product is then a handful of elementwise
multiply-adds over contiguous batch vectors, which XLA fuses and vectorises, with no strided
slicing of small trailing axes.

Entries may be Python floats, 0-d arrays (constants such as a joint placement) or batched
arrays. The Python floats 0.0 and 1.0 are *structural*: `mul` and `add` drop them at trace
time, so a rotation about a coordinate axis, an identity or a static unit vector costs nothing
where it is zero. Arithmetic is by operators only, so the same code runs on numpy (host-side
model extraction, float64) and on jax arrays (traced kernels).

Types (documentation only):

* ``Vec = tuple[x, y, z]``
* ``Mat = tuple[row0, row1, row2]``, each row a ``Vec``
* ``Motion = (Mat | None, Vec | None)``: a rigid motion [[R, p], [0, 1]]; None is the identity
  rotation or the zero translation.
"""

from __future__ import annotations

ZERO3 = (0.0, 0.0, 0.0)
EYE3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
UNIT = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def is_const(x, value: float) -> bool:
    """Whether `x` is the structural Python float `value` (0.0 or 1.0)."""
    return isinstance(x, float) and x == value


def mul(a, b):
    """a * b, with structural zeros and ones folded away."""
    if is_const(a, 0.0) or is_const(b, 0.0):
        return 0.0
    if is_const(a, 1.0):
        return b
    if is_const(b, 1.0):
        return a
    if is_const(a, -1.0):
        return -b
    if is_const(b, -1.0):
        return -a
    return a * b


def add(a, b):
    """a + b, with structural zeros folded away."""
    if is_const(a, 0.0):
        return b
    if is_const(b, 0.0):
        return a
    return a + b


def sub(a, b):
    if is_const(b, 0.0):
        return a
    if is_const(a, 0.0):
        return -b
    return a - b


def dot(a, b):
    return add(add(mul(a[0], b[0]), mul(a[1], b[1])), mul(a[2], b[2]))


def scale(s, v):
    return tuple(mul(s, x) for x in v)


def vadd(a, b):
    return tuple(add(x, y) for x, y in zip(a, b, strict=True))


def vsub(a, b):
    return tuple(sub(x, y) for x, y in zip(a, b, strict=True))


def cross(a, b):
    return (
        sub(mul(a[1], b[2]), mul(a[2], b[1])),
        sub(mul(a[2], b[0]), mul(a[0], b[2])),
        sub(mul(a[0], b[1]), mul(a[1], b[0])),
    )


def mat_vec(A, x):
    """A x."""
    return tuple(dot(row, x) for row in A)


def mat_t_vec(A, x):
    """A^T x."""
    return tuple(dot(column(A, k), x) for k in range(3))


def column(A, k: int):
    return (A[0][k], A[1][k], A[2][k])


def transpose(A):
    return tuple(column(A, k) for k in range(3))


def mat_mul(A, B):
    """A B."""
    Bt = transpose(B)
    return tuple(tuple(dot(row, col) for col in Bt) for row in A)


def compose(X, Y):
    """X Y for motions X = (R1, p1), Y = (R2, p2) (None parts are identity / zero)."""
    R1, p1 = X
    R2, p2 = Y
    R = R2 if R1 is None else (R1 if R2 is None else mat_mul(R1, R2))
    if p2 is None:
        p = p1
    else:
        moved = p2 if R1 is None else mat_vec(R1, p2)
        p = moved if p1 is None else vadd(moved, p1)
    return R, p


def from_matrix(M, rows: int = 3):
    """Motion (R, p) from a (..., 3 or 4, 4) array (indexing the trailing axes)."""
    R = tuple(tuple(M[..., i, j] for j in range(3)) for i in range(3))
    p = tuple(M[..., i, 3] for i in range(3))
    return R, p


def from_rotation(M):
    """Mat from a (..., 3, 3) array."""
    return tuple(tuple(M[..., i, j] for j in range(3)) for i in range(3))


def filled(X):
    """(R, p) with None parts replaced by the structural identity / zero."""
    R, p = X
    return (EYE3 if R is None else R), (ZERO3 if p is None else p)


def axis_rotation(code: str, c, s):
    """Rot(e_k, theta) for a coordinate axis code ("x", "-y", ...) from its cos and sin."""
    k = "xyz".index(code[-1])
    if code.startswith("-"):
        s = -s
    i, j = {0: (1, 2), 1: (2, 0), 2: (0, 1)}[k]
    R = [[1.0 if r == col else 0.0 for col in range(3)] for r in range(3)]
    R[i][i], R[j][j] = c, c
    R[i][j], R[j][i] = -s, s
    return tuple(tuple(r) for r in R)


def rodrigues(a, c, s):
    """Rot(a, theta) = c I + s [a] + (1 - c) a a^T for a unit axis `a` (Vec)."""
    t = 1.0 - c
    ta = scale(t, a)
    skew = ((0.0, -a[2], a[1]), (a[2], 0.0, -a[0]), (-a[1], a[0], 0.0))
    return tuple(
        tuple(add(add(c if r == k else 0.0, mul(s, skew[r][k])), mul(ta[r], a[k]))
              for k in range(3))
        for r in range(3)
    )


def rotation(a, code: str, c, s):
    """Rot(a, theta): the sparse form for a coordinate axis `code`, Rodrigues otherwise."""
    return axis_rotation(code, c, s) if code else rodrigues(a, c, s)


def axis_vector(a, code: str):
    """The joint axis as a Vec: structural (0, 0, +-1) for a coordinate axis code, else `a`."""
    if not code:
        return a
    e = UNIT[code[-1]]
    return scale(-1.0, e) if code.startswith("-") else e
