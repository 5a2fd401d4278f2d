"""Previews: an animation of a trajectory, and a plot of its energies."""

from .preview import plot_energy, render_animation

__all__ = ["plot_energy", "render_animation"]
