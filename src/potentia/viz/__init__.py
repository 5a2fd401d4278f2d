"""Previews (an animation of a trajectory, a plot of its energies) and the browser viewer.

``render_animation``, ``plot_energy`` and ``mp4_available`` come from
:mod:`potentia.viz.preview` (matplotlib), imported on first use so that the
command line starts without it. The viewer, :class:`potentia.viz.viewer.TrajectoryViewer`,
needs the extra ``potentia[view]``.
"""

from __future__ import annotations

__all__ = ["mp4_available", "plot_energy", "render_animation"]


def __getattr__(name: str):
    if name in __all__:
        from . import preview

        return getattr(preview, name)
    raise AttributeError(f"module 'potentia.viz' has no attribute {name!r}")
