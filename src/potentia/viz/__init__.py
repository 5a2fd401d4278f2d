"""Previews (an animation of a trajectory, a plot of its energies) and the browser viewer.

The viewer, :class:`potentia.viz.viewer.TrajectoryViewer`, needs the extra
``potentia[view]`` and is imported from its module, not here.
"""

from .preview import mp4_available, plot_energy, render_animation

__all__ = ["mp4_available", "plot_energy", "render_animation"]
