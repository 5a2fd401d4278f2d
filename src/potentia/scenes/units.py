"""The unit systems of a scene's numbers (``[simulation] units``), and the units a stored scene states.

A trajectory keeps its scene's TOML text (``/parameters/potentia/scene``); what units its numbers are in
is a fact of the scene, read here, not of the file format: ``scene_units(TrajectoryFile(path).scene)``.
"""

from __future__ import annotations

import tomllib

#: The units a scene's numbers may be in (``[simulation] units``): SI, or reduced units of the scene's own.
UNIT_SYSTEMS = ("SI", "reduced")


def scene_units(text: str) -> str:
    """The units a scene's TOML text states (``[simulation] units``): one of :data:`UNIT_SYSTEMS`.

    "SI" when the text states none, or is not a scene at all (the scene loader
    refuses an invalid value before any file is written).

    >>> scene_units('[simulation]\\nunits = "reduced"'), scene_units("")
    ('reduced', 'SI')
    """
    try:
        simulation = tomllib.loads(text).get("simulation")
    except tomllib.TOMLDecodeError:
        return UNIT_SYSTEMS[0]
    units = simulation.get("units") if isinstance(simulation, dict) else None
    return units if units in UNIT_SYSTEMS else UNIT_SYSTEMS[0]
