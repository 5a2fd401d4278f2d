"""Previews: an animation of a trajectory, and a plot of its energies."""

from .preview import mp4_available, plot_energy, render_animation

__all__ = ["mp4_available", "plot_energy", "render_animation"]
