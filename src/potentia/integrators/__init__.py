"""Time integrators, explicit to implicit, and their registry."""

from __future__ import annotations

from .base import Integrator
from .explicit import RK4, ExplicitEuler, SymplecticEuler, VelocityVerlet
from .implicit import ImplicitEuler

#: Integrator classes by the name ``Simulator(..., integrator=name)`` accepts.
INTEGRATORS: dict[str, type[Integrator]] = {
    cls.name: cls for cls in (ExplicitEuler, SymplecticEuler, VelocityVerlet, RK4, ImplicitEuler)
}


def make_integrator(spec: str | Integrator, **options) -> Integrator:
    """An integrator from its name (with constructor ``options``) or an instance.

    Parameters
    ----------
    spec : str or Integrator
        A name of :data:`INTEGRATORS`, or an instance (returned as it is).
    **options
        Keyword arguments of the named integrator's constructor (``definite``, ``solver``, ...).

    Returns
    -------
    Integrator
        The integrator.

    Raises
    ------
    ValueError
        If the name is unknown, options are given with an instance, or the integrator does not
        accept the options.
    """
    if isinstance(spec, Integrator):
        if options:
            raise ValueError("integrator options apply only when the integrator is given by name")
        return spec
    cls = INTEGRATORS.get(spec) if isinstance(spec, str) else None
    if cls is None:
        raise ValueError(f"unknown integrator {spec!r}; valid integrators: {', '.join(INTEGRATORS)}")
    try:
        return cls(**options)
    except TypeError as exc:
        raise ValueError(f"integrator {spec!r} does not accept the options {sorted(options)}: {exc}") from None


__all__ = [
    "INTEGRATORS",
    "RK4",
    "ExplicitEuler",
    "ImplicitEuler",
    "Integrator",
    "SymplecticEuler",
    "VelocityVerlet",
    "make_integrator",
]
