"""Fitting a simulation to a recorded motion: material parameters from the exact gradients of the adjoint.

:func:`fit` finds the values (a Young's modulus, a damping ratio, a term's stiffness, ...) whose simulation
best reproduces recorded positions, by L-BFGS-B on the gradients of :func:`potentia.gradients`, and returns
a :class:`FitResult`; ``potentia fit SCENE --data FILE --vary KEY`` does it for the keys of a scene
(:mod:`~potentia.fitting.scene`).

Modules: :mod:`~potentia.fitting.recording` (the recorded motion), :mod:`~potentia.fitting.simulation` (one
simulation: loss and gradient), :mod:`~potentia.fitting.driver` (the optimisation), :mod:`~potentia.fitting.result`
(the result and its table), :mod:`~potentia.fitting.scene` (the keys of a scene).
"""

from .driver import fit
from .recording import Recording, read_recording
from .result import FitResult

__all__ = ["FitResult", "Recording", "fit", "read_recording"]
