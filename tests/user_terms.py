"""Terms of a user's own that several test modules share."""

from __future__ import annotations

import numpy as np

import potentia as pt


class Morse(pt.RadialPair):
    """φ = D (1 − e^{−a (l − r0)})², a radial profile of the user's own, written in NumPy."""

    def __init__(self, pairs, D=2.0, a=3.0, r0=0.15) -> None:
        super().__init__(pairs)
        self.D, self.a, self.r0 = D, a, r0
        self.damping = np.zeros(self.size)

    def phi(self, l):
        return self.D * (1 - np.exp(-self.a * (l - self.r0))) ** 2

    def dphi(self, l):
        e = np.exp(-self.a * (l - self.r0))
        return 2 * self.D * self.a * e * (1 - e)

    def d2phi(self, l):
        e = np.exp(-self.a * (l - self.r0))
        return 2 * self.D * self.a**2 * e * (2 * e - 1)
