"""Hair: strands rooted on a spherical head, with stretch and bend springs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..system import ParticleSystem
from ..terms import BendSpring, Drag, Gravity, Sphere, Spring


@dataclass
class HairScene:
    """A built hair system.

    Attributes
    ----------
    system : ParticleSystem
    strands : (strands, points) int array, the particle indices along each strand
    head : Sphere, the head collider
    """

    system: ParticleSystem
    strands: np.ndarray
    head: Sphere


def hair(
    strands: int = 200,
    points: int = 16,
    length: float = 0.25,
    head_radius: float = 0.1,
    mass: float = 1e-4,
    stretch_stiffness: float = 50.0,
    stretch_damping: float = 0.01,
    bend_stiffness: float = 2e-4,
    head_stiffness: float = 200.0,
    head_damping: float = 0.02,
    drag: float = 2e-5,
    gravity: float = 9.81,
) -> HairScene:
    """Straight strands growing out of the upper part of a spherical head.

    Roots are spread evenly (a Fibonacci lattice) over the head above 20° of
    latitude; each strand starts straight along the head's normal. The root
    and the next point of every strand are fixed, which holds the root
    direction. Units are SI: metres, kilograms, seconds; stiffness in N/m
    (stretch, head) and J (bend, see :class:`~potentia.BendSpring`).

    Terms: :class:`Spring` along each strand (rest length: the initial
    segments), :class:`BendSpring` on consecutive triples (straight at rest),
    :class:`Sphere` for the head (centre at the origin), :class:`Gravity`
    along −z and :class:`Drag` for the air.
    """
    if strands < 1 or points < 3:
        raise ValueError(f"hair needs strands >= 1 and points >= 3, got {strands} and {points}")
    # Fibonacci lattice on the cap z > sin(20°)
    i = np.arange(strands) + 0.5
    z = 1.0 - (1.0 - np.sin(np.radians(20.0))) * i / strands
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    normals = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    s = np.linspace(0.0, length, points)
    x = (normals[:, None, :] * (head_radius + s[None, :, None])).reshape(-1, 3)
    idx = np.arange(strands * points).reshape(strands, points)
    system = ParticleSystem(x, masses=mass, fixed=idx[:, :2].ravel())
    system.add(
        Spring(np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1), stretch_stiffness, stretch_damping)
    )
    system.add(
        BendSpring(
            np.stack([idx[:, :-2].ravel(), idx[:, 1:-1].ravel(), idx[:, 2:].ravel()], 1), bend_stiffness
        )
    )
    head = system.add(Sphere((0.0, 0.0, 0.0), head_radius, head_stiffness, head_damping))
    system.add(Gravity((0.0, 0.0, -gravity)))
    if drag:
        system.add(Drag(drag))
    return HairScene(system, idx, head)
