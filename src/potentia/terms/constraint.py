"""Witkin's constraint forces for a constraint function of the user's own (note §5)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .. import _validate as check
from . import _kernels as kern
from ._hyperdual import HyperDual
from .base import Term
from .parameters import derivatives_doc, setter_doc, validated

#: Upper bound on the floats held by one hyper-dual evaluation; instances are
#: processed in chunks below it.
_CHUNK_FLOATS = 1 << 22


class Constraint(Term):
    """Penalty force of a user-defined constraint C(p) = 0 (note §5, Witkin).

    For each of m instances, ``function`` maps the positions of its k
    particles to r constraint values. The library forms::

        U = ks/2 |C|²,    f = −Jᵀ (ks C + kd dC/dt),    dC/dt = J v,   J = ∂C/∂p

    and the Jacobians of NOTES.md ("Witkin constraint")::

        ∂f/∂v = −kd JᵀJ
        ∂f/∂x = −ks (JᵀJ + Σ_r C_r ∇²C_r) − kd Σ_r Ċ_r ∇²C_r − kd Jᵀ ∂(J v)/∂x

    With ``definite=True`` only the Gauss–Newton part −ks JᵀJ is kept.

    **In a periodic box** ``function`` sees each instance's particles at the
    images nearest its first one (p_a = p_0 + minimum image of p_a − p_0), so a
    constraint on separations is measured as every pair term measures them.

    **How J and ∇²C are obtained.** ``function`` is evaluated once more on
    hyper-dual numbers (:mod:`potentia.terms._hyperdual`, Fike & Alonso 2011),
    which yields J and every ∇²C_r exactly, to rounding, with no step size:
    this is automatic differentiation, not finite differences. Write
    ``function`` with NumPy arithmetic and ufuncs (``np.sqrt``,
    ``np.linalg.norm``, ``np.cross``, ``np.sum``, indexing, ...); an
    unsupported operation is reported when the term is added. If
    ``jacobian`` is given it supplies J (checked against ``function`` when
    the term is added) and ∇²C is obtained by differentiating it.

    Parameters
    ----------
    indices : (m, k) int array
        The particles of each instance.
    function : callable
        ``function(p)`` with p of shape (m, k, 3) returns C of shape (m, r)
        (or (m,) for r = 1).
    stiffness : float or (m,) array, ks >= 0
    damping : float or (m,) array, kd >= 0
    jacobian : callable, optional
        ``jacobian(p)`` returns J of shape (m, r, k, 3).

    Examples
    --------
    Keep particle 0 on the unit sphere about the origin:

    >>> import numpy as np, potentia as pt
    >>> s = pt.ParticleSystem([[0.0, 0.0, 1.5]])
    >>> on_sphere = lambda p: np.linalg.norm(p[:, 0], axis=-1)[:, None] - 1.0
    >>> _ = s.add(pt.Constraint([[0]], on_sphere, stiffness=100.0))
    >>> s.forces().round(6)
    array([[  0.,   0., -50.]])
    """

    _box = kern.OPEN_SPACE
    parameters = ("stiffness", "damping")

    def __init__(
        self,
        indices,
        function: Callable,
        stiffness,
        damping=0.0,
        jacobian: Callable | None = None,
    ) -> None:
        arr = np.asarray(indices)
        width = arr.shape[1] if arr.ndim == 2 else -1
        if width < 1:
            raise ValueError(f"Constraint: indices must have shape (m, k), got {arr.shape}")
        self.indices = check.index_tuples(arr, "Constraint: indices", width)
        if not callable(function):
            raise ValueError("Constraint: function must be callable as function(p) -> C")
        if jacobian is not None and not callable(jacobian):
            raise ValueError("Constraint: jacobian must be None or callable as jacobian(p) -> J")
        self.function, self.jacobian = function, jacobian
        m = self.size
        self.stiffness = check.coefficient(stiffness, "Constraint: stiffness", m)
        self.damping = check.coefficient(damping, "Constraint: damping", m)

    @property
    def size(self) -> int:
        """Number of instances m."""
        return self.indices.shape[0]

    @property
    def label(self) -> str:
        name = getattr(self.function, "__name__", "function")
        return f"Constraint[{name}]" if name != "<lambda>" else "Constraint"

    # -- validation ------------------------------------------------------------
    def bind(self, system) -> None:
        check.indices_in_range(self.indices, f"{self.label}: indices", system.n)
        self._box = kern.image_box(system.box)
        p = self._positions(system.x, self.indices)
        C = self._values(p)
        self.rows = C.shape[1]
        try:
            C2, J, _ = self._derivatives(system.x, second=True)
        except Exception as exc:  # the user's function failed under differentiation
            raise ValueError(f"{self.label}: cannot differentiate function: {exc}") from None
        if self.jacobian is not None:
            self._check_jacobian(p, C, J)

    def _positions(self, x: np.ndarray, indices: np.ndarray) -> np.ndarray:
        """p = x[indices] (m, k, 3), each instance's particles at the images nearest its first (periodic box)."""
        p = x[indices]
        m, k = indices.shape
        if self._box is kern.OPEN_SPACE or k == 1:
            return p
        d = np.empty((m * (k - 1), 3))
        kern.element_separations(x, np.ascontiguousarray(indices[:, 1:]).reshape(-1), x,
                                 np.repeat(indices[:, 0], k - 1), self._box, d)  # fmt: skip
        p[:, 1:] = p[:, :1] + d.reshape(m, k - 1, 3)
        return p

    def _values(self, p: np.ndarray) -> np.ndarray:
        try:
            C = np.asarray(self.function(p), dtype=np.float64)
        except Exception as exc:
            raise ValueError(f"{self.label}: function(p) failed on p of shape {p.shape}: {exc}") from None
        if C.ndim == 1:
            C = C[:, None]
        if C.ndim != 2 or C.shape[0] != self.size:
            raise ValueError(f"{self.label}: function(p) must return shape ({self.size}, r), got {C.shape}")
        if not np.all(np.isfinite(C)):
            e = int(np.argwhere(~np.isfinite(C))[0, 0])
            raise ValueError(f"{self.label}: function(p) is not finite for instance {e}")
        return C

    def _check_jacobian(self, p, C, J):
        """Compare the user's J with central differences of C (relative 1e-6)."""
        m, k = self.indices.shape
        h = 1e-6 * max(1.0, float(np.abs(p).max()))
        fd = np.empty_like(J)
        for i in range(3 * k):
            dp = np.zeros(3 * k)
            dp[i] = h
            dp = dp.reshape(k, 3)
            fd[:, :, i] = (self._values(p + dp) - self._values(p - dp)) / (2 * h)
        err = np.abs(J - fd).max() / max(np.abs(fd).max(), np.abs(J).max(), 1e-300)
        if err > 1e-6:
            e = int(np.unravel_index(np.argmax(np.abs(J - fd)), J.shape)[0])
            raise ValueError(
                f"{self.label}: jacobian(p) does not match the derivative of function(p) "
                f"(relative error {err:.1e}, worst at instance {e})"
            )

    # -- derivatives -------------------------------------------------------------
    def _derivatives(self, x, second: bool):
        """C (m, r), J (m, r, N) and, if ``second``, H (m, r, N, N) with N = 3k."""
        m, k = self.indices.shape
        N = 3 * k
        r = getattr(self, "rows", 1)
        chunk = max(1, _CHUNK_FLOATS // (N * (N if second else 1) * max(r, N)))
        out = [], [], []
        for start in range(0, m, chunk):
            p = self._positions(x, self.indices[start : start + chunk])
            C, J, H = self._chunk(p, second)
            for lst, val in zip(out, (C, J, H), strict=True):
                lst.append(val)
        C, J = np.concatenate(out[0]), np.concatenate(out[1])
        H = np.concatenate(out[2]) if second else None
        return C, J, H

    def _chunk(self, p, second):
        m, k, _ = p.shape
        if self.jacobian is None:
            val = self.function(HyperDual.seed(p, second))
            if not isinstance(val, HyperDual):  # C does not depend on p
                val = HyperDual(np.asarray(val, dtype=float))
            a, b, d = val.derivatives()
            C = a.reshape(m, -1)
            r = C.shape[1]
            J = np.zeros((m, r, 3 * k)) if b is None else np.moveaxis(b.reshape(3 * k, m, r), 0, -1)
            H = None
            if second:
                H = (
                    np.zeros((m, r, 3 * k, 3 * k))
                    if d is None
                    else np.moveaxis(d.reshape(3 * k, 3 * k, m, r), (0, 1), (-2, -1))
                )
            return C, J, H
        C = self._values(p)
        r = C.shape[1]
        if not second:
            J = np.asarray(self.jacobian(p), dtype=float)
            return C, self._jacobian_shape(J, m, r, k), None
        val = self.jacobian(HyperDual.seed(p, second=False))
        if not isinstance(val, HyperDual):
            val = HyperDual(np.asarray(val, dtype=float))
        a, b, _ = val.derivatives()
        J = self._jacobian_shape(a, m, r, k)
        # b[i, e, r, j] = ∂J[e, r, j]/∂p_i = ∂²C_r/∂p_i∂p_j
        H = np.zeros((m, r, 3 * k, 3 * k)) if b is None else np.moveaxis(b.reshape(3 * k, m, r, 3 * k), 0, 2)
        return C, J, H

    def _jacobian_shape(self, J, m, r, k):
        if J.shape != (m, r, k, 3):
            raise ValueError(f"{self.label}: jacobian(p) must return shape {(m, r, k, 3)}, got {J.shape}")
        return J.reshape(m, r, 3 * k)

    # -- Term interface ------------------------------------------------------------
    def energy(self, x, v) -> float:
        C = self._values(self._positions(x, self.indices))
        return float(0.5 * np.dot(self.stiffness, np.sum(C * C, axis=1)))

    def _velocities(self, v):
        return v[self.indices].reshape(self.size, -1)

    def add_forces(self, x, v, f) -> None:
        np.add.at(f, self.indices, self._instance_forces(x, v, self.stiffness, self.damping))

    def _instance_forces(self, x, v, ks, kd) -> np.ndarray:
        """The forces (m, k, 3) of every instance on its particles, −Jᵀ(ks C + kd J v), at the coefficients given."""
        C, J, _ = self._derivatives(x, second=False)
        Cdot = np.einsum("erj,ej->er", J, self._velocities(v))
        lam = ks[:, None] * C + kd[:, None] * Cdot
        fe = -np.einsum("erj,er->ej", J, lam)
        return fe.reshape(self.indices.shape + (3,))

    @derivatives_doc(
        """∂f/∂ks or ∂f/∂kd of every instance (note §5): f = −Jᵀ(ks C + kd J v) is linear in both, so these are
        the instance's own forces at (ks, kd) = (1, 0) and (0, 1): −Jᵀ C and −Jᵀ J v.""",
        ('name : {"stiffness", "damping"}', "ks or kd, one per instance."),
        ("(m, k) int64", "The particles of each instance."),
        ("(m, k, 3) float64", "∂f_α/∂θ_e on the instance's particles."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        one, zero = np.ones(self.size), np.zeros(self.size)
        ks, kd = (one, zero) if name == "stiffness" else (zero, one)
        return self.indices, self._instance_forces(x, v, ks, kd)

    @setter_doc(
        "Set ``stiffness`` ks or ``damping`` kd, (m,) >= 0.",
        '{"stiffness", "damping"}',
        ("(m,) array_like", "The new values, >= 0."),
    )
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        setattr(self, name, validated(self, name, values))

    def add_jacobians(self, x, v, jac, definite) -> None:
        C, J, H = self._derivatives(x, second=not definite)
        JtJ = np.einsum("eri,erj->eij", J, J)
        ks, kd = self.stiffness[:, None, None], self.damping[:, None, None]
        dfdx = -ks * JtJ
        if not definite:
            ve = self._velocities(v)
            Cdot = np.einsum("erj,ej->er", J, ve)
            lam = self.stiffness[:, None] * C + self.damping[:, None] * Cdot
            G = np.einsum("erij,ei->erj", H, ve)  # ∂(J v)/∂x
            dfdx -= np.einsum("er,erij->eij", lam, H) + kd * np.einsum("eri,erj->eij", J, G)
        dfdv = -kd * JtJ if self.damping.any() else None
        k = self.indices.shape[1]
        jac.add_blocks(
            self.indices,
            dfdx=_element_blocks(dfdx, k),
            dfdv=None if dfdv is None else _element_blocks(dfdv, k),
        )


def _element_blocks(A: np.ndarray, k: int) -> np.ndarray:
    """(m, 3k, 3k) element matrices as (m, k, k, 3, 3) blocks."""
    return A.reshape(-1, k, 3, k, 3).transpose(0, 1, 3, 2, 4)
