"""What a scene is made of: particles, the terms acting on them, and what to draw."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..system import ParticleSystem
from ..terms import Term


@dataclass
class Structure:
    """Particles and terms that a scene is made of.

    Attributes
    ----------
    positions : (n, 3) array
        Positions (m).
    velocities : (n, 3) array
        Velocities (m/s).
    masses : (n,) array
        m_i (kg).
    fixed : (n,) bool array
        The fixed particles.
    terms : list of Term
        The terms acting on them.
    drawing : dict of name -> int array
        The connectivity to draw: ``strands`` (S, P) polylines (a shorter strand padded with −1),
        ``grid`` (rows, cols) of a sheet, ``springs`` (m, 2).
    drives : list of (indices, motion)
        Particles to drive (:meth:`ParticleSystem.drive`) once the terms are added.
    box : None or (3,) array
        The edges (m) of a periodic box (:class:`ParticleSystem`'s ``box``), or None for open space.
    sag_free_report : None or SagFreeReport
        What :func:`potentia.sag_free` balanced, for strands made with ``sag_free=True``.
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    fixed: np.ndarray
    terms: list[Term] = field(default_factory=list)
    drawing: dict[str, np.ndarray] = field(default_factory=dict)
    drives: list[tuple[np.ndarray, object]] = field(default_factory=list)
    box: np.ndarray | None = None
    sag_free_report: object | None = None

    def system(self) -> ParticleSystem:
        """A ParticleSystem with these particles, terms and drives.

        Returns
        -------
        ParticleSystem
            A new system; the terms are added to it (and bound), the drives set.
        """
        s = ParticleSystem(self.positions, self.velocities, self.masses, self.fixed, box=self.box)
        for term in self.terms:
            s.add(term)
        for indices, motion in self.drives:
            s.drive(indices, motion)
        return s


def strand_table(counts) -> np.ndarray:
    """(S, max count) particle indices of contiguous strands, padded with −1 after each strand's end."""
    counts = np.asarray(counts, dtype=np.int64)
    table = np.full((len(counts), int(counts.max(initial=0))), -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for s, (start, c) in enumerate(zip(starts, counts, strict=True)):
        table[s, :c] = np.arange(start, start + c)
    return table
