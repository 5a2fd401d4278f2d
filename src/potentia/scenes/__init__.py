"""Builders of common structures (hair for now; rope, cloth and orbits to come)."""

from .hair import HairScene, hair

__all__ = ["HairScene", "hair"]
