"""The derivatives of the terms' forces with respect to their parameters, ∂f/∂θ, and what they share.

Every built-in term lists what :func:`potentia.gradients` can differentiate with respect to in
:attr:`Term.parameters <potentia.Term.parameters>` and gives ∂f/∂θ entry by entry through
:meth:`Term.parameter_derivatives <potentia.Term.parameter_derivatives>`: a pair
``(elements (p, q), D (p, q, 3))`` with D[e, α] = ∂f_{elements[e, α]}/∂θ_e. This module holds what the
terms share to compute them and what their users need to apply them:

* :func:`element_forces`: the forces of every element *alone* on its own particles, by the term's own
  compiled force kernel. A force linear in a coefficient c (a stiffness, a damping) is c g(x, v), so
  ∂f/∂c_e is the element's force with c_e = 1 and the other coefficients 0: the kernel that computes
  the force computes its derivative, and no formula is written twice.
* :func:`whole`, :func:`per_particle`: the layouts of a scalar parameter (one row moving every
  particle) and of a parameter with one entry per particle.
* :func:`validated`: the new values of :meth:`Term.set_parameter`, checked as the constructor
  checks them, with one-line errors naming the term, the parameter and the entry.
* :func:`parameter_jacobian` and :func:`contract`: ∂f/∂θ as a sparse (3n, p) matrix, and the product
  wᵀ ∂f/∂θ with a (n, 3) array w (the adjoint's λ), without forming the matrix.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
import scipy.sparse as sp

from .. import _validate as check

if TYPE_CHECKING:
    from .base import Term

__all__ = [
    "Derivation",
    "PenaltyCoefficients",
    "contract",
    "contract_masses",
    "derived_parameters",
    "derivatives_doc",
    "element_forces",
    "parameter_jacobian",
    "per_particle",
    "setter_doc",
    "componentwise",
    "validated",
    "whole",
]


@dataclass(frozen=True)
class Derivation:
    """How one parameter of a term (or the system's masses) depends on a field of an object it was made from.

    :func:`potentia.strands` gives each term it builds a list of these in the attribute ``derivations``,
    one per (material field, parameter) that depends on it, and :meth:`potentia.ParticleSystem.derived_parameters`
    collects them, so that a gradient with respect to ``(material, "young_modulus")`` follows by the chain rule
    from the gradients with respect to the terms' parameters and the masses.

    Parameters
    ----------
    source : object
        The object whose field it is (a :class:`~potentia.StrandMaterial`).
    field : str
        The field (``"young_modulus"``, ...).
    name : str
        The term's parameter (one of its ``parameters``), or ``"masses"``: the system's masses, (n,).
    derivative : ndarray or None
        dθ/d(field), shaped like the parameter (units of θ per unit of the field); None when ``refused``.
    refused : str
        Empty, or why the dependence cannot be differentiated (a gradient with respect to the field is then
        refused with this line).
    """

    source: object
    field: str
    name: str
    derivative: np.ndarray | None
    refused: str = ""


#: The layout of a scalar parameter's elements, for :func:`derivatives_doc`: one row, every particle (:func:`whole`).
SCALAR = ("(1, n) int64", "Every particle (the parameter is a scalar).")


def derived_parameters(terms, source, field: str) -> list[tuple[Term | None, str, np.ndarray]]:
    """The :class:`Derivation` records of ``terms`` for ``field`` of ``source`` (itself, or else an equal one).

    Parameters
    ----------
    terms : list of Term
        The terms to search (a system's, or a Structure's).
    source : object
        The object the terms were made from (a :class:`~potentia.StrandMaterial`).
    field : str
        One of its fields.

    Returns
    -------
    list of (Term or None, str, ndarray)
        (term, parameter name, dθ/d(field) shaped like the parameter); (None, ``"masses"``, dm/d(field) (n,))
        for the masses. Empty where nothing depends on the field.

    Raises
    ------
    ValueError
        If no term was made from ``source``, ``source`` has no field ``field``, or the dependence cannot be
        differentiated (the line says why).
    """
    records = [(t, d) for t in terms for d in getattr(t, "derivations", ())]
    mine = [(t, d) for t, d in records if d.source is source] or [(t, d) for t, d in records if d.source == source]
    kind = type(source).__name__
    if not mine:
        raise ValueError(f"derived_parameters: no term of the system was made from this {kind} (potentia.strands "
                         "records what it builds from its material)")  # fmt: skip
    fields = getattr(type(source), "__dataclass_fields__", None)
    if (field not in fields) if fields is not None else not hasattr(source, field):
        known = f"; it has {', '.join(fields)}" if fields is not None else ""
        raise ValueError(f"derived_parameters: {kind} has no field {field!r}{known}")
    out = []
    for t, d in mine:
        if d.field != field:
            continue
        if d.refused:
            raise ValueError(f"derived_parameters: {kind}.{field}: {d.refused}")
        out.append((None, "masses", d.derivative) if d.name == "masses" else (t, d.name, d.derivative))
    return out


def derivatives_doc(summary: str, name: tuple[str, str], elements: tuple[str, str], D: tuple[str, str]) -> Callable:
    """Give a term's ``parameter_derivatives`` its numpydoc docstring: its own summary, then the shared sections.

    Parameters
    ----------
    summary : str
        What the derivatives are: the formula, in the note's notation, and the section of the note.
    name : (str, str)
        The type line of ``name`` (the parameters: ``{"stiffness", "damping"}``, say) and its description
        (what each is, with units).
    elements : (str, str)
        The shape of the returned elements and what they are.
    D : (str, str)
        The shape of the returned derivatives and what they are, with units.

    Returns
    -------
    callable
        A decorator that sets the method's ``__doc__`` and returns the method.
    """
    layout = "See :meth:`potentia.Term.parameter_derivatives` for the layout."
    text = "\n".join([inspect.cleandoc(summary), "", layout, "",
                      "Parameters", "----------", _item(*name), _item("x : (n, 3) float64", "Positions (m)."),
                      _item("v : (n, 3) float64", "Velocities (m/s)."), "", "Returns", "-------",
                      _item(f"elements : {elements[0]}", elements[1]), _item(f"D : {D[0]}", D[1]), "", "Raises",
                      "------", _item("ValueError", "If the term has no parameter ``name``."), ""])  # fmt: skip
    return _documents(text)


def setter_doc(summary: str, name: str, values: tuple[str, str], refused: str = "negative or not finite") -> Callable:
    """Give a term's ``set_parameter`` its numpydoc docstring: its own summary, then the shared sections.

    Parameters
    ----------
    summary : str
        What is set, with units and the values allowed.
    name : str
        The type line of ``name``: the parameters (``{"stiffness", "damping"}``, say).
    values : (str, str)
        The type and shape of the values, and what they are (units, the values allowed).
    refused : str
        What else about the values is refused besides their shape.

    Returns
    -------
    callable
        A decorator that sets the method's ``__doc__`` and returns the method.
    """
    text = "\n".join([inspect.cleandoc(summary), "", "Every solver reads the new values (see "
                      ":meth:`potentia.Term.set_parameter`).", "", "Parameters", "----------",
                      _item(f"name : {name}", "The parameter."), _item(f"values : {values[0]}", values[1]), "",
                      "Raises", "------", _item("ValueError", "If the term has no parameter ``name``, or the values "
                                                             f"are of the wrong shape or {refused}."), ""])  # fmt: skip
    return _documents(text)


def _item(head: str, description: str) -> str:
    """A numpydoc entry: its head line, then its description indented by four spaces."""
    return f"{head}\n    {' '.join(inspect.cleandoc(description).split())}"


def _documents(text: str) -> Callable:
    def apply(method: Callable) -> Callable:
        method.__doc__ = text
        return method

    return apply


def element_forces(elements: np.ndarray, x: np.ndarray, v: np.ndarray, add: Callable) -> np.ndarray:
    """The force of every element alone on each of its particles, by a term's own force kernel.

    Each element gets copies of its particles of its own (``x[elements]``), so that the kernel's
    scatter into the force array writes element e's forces into rows of its own, without races.

    Parameters
    ----------
    elements : (m, q) int array
        The particles of each element (no negative entries).
    x : (n, 3) float64
        Positions (m).
    v : (n, 3) float64
        Velocities (m/s).
    add : callable
        ``add(xg, vg, columns, order, starts, f)``: calls the term's force kernel on the copies
        ``xg``, ``vg`` ((m q, 3) float64), with the element's particles ``columns`` (a list of q (m,)
        int64 arrays, one per position in the element) in the race-free blocks ``order``, ``starts``
        (``_kernels.partition``'s layout), adding the forces into ``f`` (m q, 3).

    Returns
    -------
    (m, q, 3) float64
        The force (N) of element e on its particle elements[e, α], at [e, α].
    """
    elements = np.asarray(elements, dtype=np.int64)
    m, q = elements.shape
    flat = elements.reshape(-1)
    xg = np.ascontiguousarray(x[flat])
    vg = np.ascontiguousarray(v[flat])
    slots = np.arange(m * q, dtype=np.int64).reshape(m, q)
    columns = [np.ascontiguousarray(slots[:, a]) for a in range(q)]
    blocks = max(1, numba.get_num_threads())
    bounds = np.linspace(0, m, blocks + 1).round().astype(np.int64)
    starts = np.append(bounds, m)  # every element's rows are its own: no boundary elements
    f = np.zeros((m * q, 3))
    add(xg, vg, columns, np.arange(m, dtype=np.int64), starts, f)
    return f.reshape(m, q, 3)


def whole(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The layout of a scalar parameter: one row moving every particle.

    Parameters
    ----------
    f : (n, 3) float64
        ∂f_i/∂θ of every particle (N per unit of θ).

    Returns
    -------
    elements : (1, n) int64
        Every particle.
    D : (1, n, 3) float64
        ``f`` as one row.
    """
    n = f.shape[0]
    return np.arange(n, dtype=np.int64)[None], np.ascontiguousarray(f, dtype=np.float64)[None]


def componentwise(scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The layout of a uniform vector parameter g (3,) whose force is f_i = s_i g + ...: ∂f_i/∂g_a = s_i e_a.

    Parameters
    ----------
    scale : (n,) float64
        s_i of every particle (a mass for gravity's g, a drag coefficient for the wind's w0).

    Returns
    -------
    elements : (3, n) int64
        Every particle, for each component of g.
    D : (3, n, 3) float64
        D[a, i] = s_i e_a.
    """
    n = scale.shape[0]
    D = np.zeros((3, n, 3))
    for a in range(3):
        D[a, :, a] = scale
    return np.broadcast_to(np.arange(n, dtype=np.int64), (3, n)).copy(), D


def per_particle(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The layout of a parameter with one entry per particle that moves that particle's force alone.

    Parameters
    ----------
    f : (n, 3) float64
        ∂f_i/∂θ_i of every particle i (N per unit of θ).

    Returns
    -------
    elements : (n, 1) int64
        Particle i for entry i.
    D : (n, 1, 3) float64
        ``f`` with one row per particle.
    """
    n = f.shape[0]
    return np.arange(n, dtype=np.int64)[:, None], np.ascontiguousarray(f, dtype=np.float64)[:, None]


def validated(term: Term, name: str, values, *, signed: bool = False, positive: bool = False) -> np.ndarray:
    """New values of a term's parameter, checked: its shape, finite, and of the sign the term allows.

    Parameters
    ----------
    term : Term
        The term (its :meth:`~potentia.Term.get_parameter` gives the shape).
    name : str
        One of ``term.parameters``.
    values : array_like
        The new values, shaped as ``term.get_parameter(name)`` (a number for a scalar parameter).
    signed : bool
        Negative values are allowed.
    positive : bool
        Zero is refused too (ignored with ``signed``).

    Returns
    -------
    ndarray
        A new C-contiguous float64 array of the parameter's shape.

    Raises
    ------
    ValueError
        In one line, naming the term and the parameter: for values that are not numbers, of another
        shape, not finite, or of a sign the parameter does not take.
    """
    shape = term.get_parameter(name).shape
    what = f"{term.label}: {name}"
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be numbers of shape {shape}: {' '.join(str(exc).split())}") from None
    if arr.shape != shape:
        raise ValueError(f"{what} must have shape {shape} (as get_parameter gives it), got {arr.shape}")
    flat = check.coefficient(
        arr if arr.ndim == 0 else arr.reshape(-1), what, arr.size, signed=signed, positive=positive
    )  # a scalar is named without an index
    return flat.reshape(shape).copy()  # C-contiguous (np.ascontiguousarray would make a scalar 1-d)


def parameter_jacobian(term: Term, name: str, x: np.ndarray, v: np.ndarray) -> sp.csr_array:
    """∂f/∂θ of one parameter of a term as a sparse matrix, from :meth:`~potentia.Term.parameter_derivatives`.

    Parameters
    ----------
    term : Term
        A term bound to a system of n particles.
    name : str
        One of ``term.parameters``.
    x : (n, 3) float64
        Positions (m).
    v : (n, 3) float64
        Velocities (m/s).

    Returns
    -------
    scipy.sparse.csr_array, shape (3n, p)
        Row 3i + a, column e: ∂f_{i,a}/∂θ_e, θ the flattened parameter (C order).

    Raises
    ------
    ValueError
        If the term has no parameter ``name``, or its derivatives are not shaped as the protocol says.
    """
    elements, D = _checked(term, name, x, v)
    p, q = elements.shape
    e = np.repeat(np.arange(p), q)
    i = elements.reshape(-1)
    keep = i >= 0
    rows = (3 * i[keep, None] + np.arange(3)).reshape(-1)
    cols = np.repeat(e[keep], 3)
    data = D.reshape(-1, 3)[keep].reshape(-1)
    return sp.csr_array((data, (rows, cols)), shape=(3 * x.shape[0], p))


def contract(term: Term, name: str, x: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """wᵀ ∂f/∂θ for one parameter of a term: Σ_α w[elements[e, α]] · D[e, α] for every entry e.

    Parameters
    ----------
    term : Term
        A term bound to a system of n particles.
    name : str
        One of ``term.parameters``.
    x : (n, 3) float64
        Positions (m).
    v : (n, 3) float64
        Velocities (m/s).
    w : (n, 3) float64
        The vector to contract with (an adjoint λ, in units of its own per N).

    Returns
    -------
    ndarray
        Shaped like the parameter (``term.get_parameter(name).shape``): wᵀ ∂f/∂θ.

    Raises
    ------
    ValueError
        If the term has no parameter ``name``, or its derivatives are not shaped as the protocol says.
    """
    elements, D = _checked(term, name, x, v)
    return _contracted(elements, D, w).reshape(term.get_parameter(name).shape)


def contract_masses(terms, x: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """wᵀ ∂f/∂m: the forces' part of a gradient with respect to the masses, summed over the terms that read them.

    The terms with ``uses_masses`` (:class:`~potentia.Gravity`: ∂f_i/∂m_i = g) through their
    :meth:`~potentia.Term.mass_derivatives`; the masses' part in the equations of motion (M a = f) is the
    caller's.

    Parameters
    ----------
    terms : list of Term
        The terms (a system's ``terms``).
    x : (n, 3) float64
        Positions (m).
    v : (n, 3) float64
        Velocities (m/s).
    w : (n, 3) float64
        The vector to contract with.

    Returns
    -------
    (n,) float64
        Σ_terms wᵀ ∂f/∂m_j for every particle j.

    Raises
    ------
    NotImplementedError
        If a term reads the masses and does not provide their derivatives (:class:`~potentia.HairInteraction`).
    """
    out = np.zeros(x.shape[0])
    for t in terms:
        if t.uses_masses:
            out += _contracted(*t.mass_derivatives(x, v), w)
    return out


def _contracted(elements: np.ndarray, D: np.ndarray, w) -> np.ndarray:
    """Σ_α w[elements[e, α]] · D[e, α] for every row e, (p,); negative indices add nothing."""
    w = np.asarray(w, dtype=np.float64).reshape(-1, 3)
    elements = np.asarray(elements, dtype=np.int64)
    wg = np.where((elements >= 0)[..., None], w[np.maximum(elements, 0)], 0.0)
    return np.einsum("eqa,eqa->e", wg, np.asarray(D, dtype=np.float64))


def _checked(term: Term, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``term.parameter_derivatives(name, x, v)``, with its shapes checked against the protocol."""
    elements, D = term.parameter_derivatives(name, x, v)
    elements, D = np.asarray(elements), np.asarray(D, dtype=np.float64)
    p = term.get_parameter(name).size
    if elements.ndim != 2 or elements.shape[0] != p or D.shape != (*elements.shape, 3):
        raise ValueError(f"{term.label}: parameter_derivatives({name!r}) must return elements (p, q) and D (p, q, 3) "
                         f"with p = {p}, got {elements.shape} and {D.shape}")  # fmt: skip
    return elements, D


class PenaltyCoefficients:
    """What colliders share for their parameters: a force −(ks C + kd Ċ) ∇C linear in the scalars ks and kd.

    The one-sided penalty of note §5. A class that mixes it in (before :class:`~potentia.Term`) provides
    ``_penalty_forces(x, v, ks, kd, f)``, its own force evaluation at the coefficients given (its kernel), and
    ``_coefficients_changed()``, which refreshes what it derives from ``stiffness`` and ``damping``; with
    ``positive_stiffness`` a stiffness of 0 is refused.
    """

    parameters = ("stiffness", "damping")
    positive_stiffness = False

    @derivatives_doc(
        """∂f/∂ks or ∂f/∂kd of every particle: the collider's own force at (ks, kd) = (1, 0) or (0, 1).

        While C < 0, ∂f/∂ks = −C ∇C and ∂f/∂kd = −Ċ ∇C (Ċ the normal velocity relative to the surface);
        zero elsewhere (note §5, one-sided).""",
        ('name : {"stiffness", "damping"}', "ks (N/m) or kd (N s/m), scalars."),
        SCALAR,
        ("(1, n, 3) float64", "∂f_i/∂θ (m or m/s)."),
    )
    def parameter_derivatives(self, name: str, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._check_parameter(name)
        f = np.zeros_like(x)
        self._penalty_forces(x, v, *((1.0, 0.0) if name == "stiffness" else (0.0, 1.0)), f)
        return whole(f)

    @setter_doc("Set ``stiffness`` ks (N/m) or ``damping`` kd (N s/m), scalars >= 0.", '{"stiffness", "damping"}',
                ("float", "The new value."), "negative (a stiffness of 0 too where the collider refuses it) or not "
                "finite")  # fmt: skip
    def set_parameter(self, name: str, values) -> None:
        self._check_parameter(name)
        positive = self.positive_stiffness and name == "stiffness"
        setattr(self, name, float(validated(self, name, values, positive=positive)))
        self._coefficients_changed()
