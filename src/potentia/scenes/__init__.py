"""Scenes: TOML descriptions of simulations, their generators, and the built-in ones."""

from .generators import GENERATORS, Structure, cloth, hair, hair_from_model, orbit, rope
from .scene import Scene, SceneError, builtin_names, builtin_text, load_scene, scene_from_text
from .schema import reference

__all__ = [
    "GENERATORS",
    "Scene",
    "SceneError",
    "Structure",
    "builtin_names",
    "builtin_text",
    "cloth",
    "hair",
    "hair_from_model",
    "load_scene",
    "orbit",
    "reference",
    "rope",
    "scene_from_text",
]
