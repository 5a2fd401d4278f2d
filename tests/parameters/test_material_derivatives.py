"""d(parameter)/d(material field) of what pt.strands builds, against strands rebuilt with the field moved."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import potentia as pt
from potentia.scenes.strands import material_derivatives


def _curves():
    """Two curly strands of different sampling."""
    out = []
    for s, points in enumerate((9, 12)):
        t = np.linspace(0.0, 1.0, points)
        out.append(np.stack([0.01 * np.cos(9 * t + s) + 0.05 * s, 0.01 * np.sin(9 * t + s), 0.5 - 0.2 * t], 1))
    return out


MATERIAL = pt.StrandMaterial(density=1300.0, radius=5e-5, young_modulus=3.9e9, shear_modulus=0.9e9,
                             damping_ratio=0.3, bend_damping=2e-3)  # fmt: skip
FIELDS = [f.name for f in dataclasses.fields(pt.StrandMaterial)]


def _values(structure) -> dict:
    """Every parameter of every term, by (term position, name), and the masses."""
    out = {("masses",): structure.masses}
    for i, t in enumerate(structure.terms):
        for name in t.parameters:
            out[(i, name)] = t.get_parameter(name)
    return out


@pytest.mark.parametrize("model", ["elastic-rod", "bend-spring"])
@pytest.mark.parametrize("field", FIELDS)
def test_derivatives_match_rebuilt_strands(model, field):
    built = pt.strands(_curves(), MATERIAL, model=model)
    value = getattr(MATERIAL, field)
    h = 1e-6 * value
    up = _values(pt.strands(_curves(), MATERIAL.replace(**{field: value + h}), model=model))
    down = _values(pt.strands(_curves(), MATERIAL.replace(**{field: value - h}), model=model))
    predicted = {}
    position = {id(t): i for i, t in enumerate(built.terms)}
    for term, name, d in material_derivatives(built, MATERIAL, field):
        key = ("masses",) if term is None else (position[id(term)], name)
        assert key not in predicted
        assert d.shape == (built.masses.shape if term is None else term.get_parameter(name).shape)
        predicted[key] = d
    seen = 0
    for key, a in up.items():
        numeric = (a - down[key]) / (2 * h)
        exact = predicted.get(key, np.zeros_like(numeric))  # a parameter with no record must not move
        scale = max(np.abs(numeric).max(initial=0.0), np.abs(exact).max(initial=0.0))
        if scale == 0.0:
            continue
        seen += 1
        assert np.abs(exact - numeric).max() <= 1e-7 * scale, (key, np.abs(exact - numeric).max() / scale)
    assert seen == len(predicted)  # every record is of a parameter that moves


def test_the_system_resolves_the_material():
    built = pt.strands(_curves(), MATERIAL)
    s = built.system()
    s.add(pt.Gravity())
    a = s.derived_parameters(MATERIAL, "young_modulus")
    b = material_derivatives(built, MATERIAL, "young_modulus")
    assert [(t, n) for t, n, _ in a] == [(t, n) for t, n, _ in b] and len(
        a
    ) == 4  # stretch, its damping, bend, bend damping
    # an equal material is the same material; a different one built nothing
    assert len(s.derived_parameters(MATERIAL.replace(), "young_modulus")) == 4
    with pytest.raises(ValueError, match=r"^derived_parameters: no term of the system was made from this "):
        s.derived_parameters(MATERIAL.replace(radius=1e-4), "young_modulus")


def test_a_field_nothing_depends_on_gives_no_entries():
    built = pt.strands(_curves(), MATERIAL, model="bend-spring")
    assert material_derivatives(built, MATERIAL, "shear_modulus") == []


def test_undifferentiable_dependences_are_refused_in_one_line():
    plain = pt.strands(_curves(), MATERIAL.replace(bend_damping=0.0))
    with pytest.raises(ValueError, match=r"^derived_parameters: StrandMaterial.bend_damping: it is 0, so the strands "
                                         r"were built without a BendDamper"):  # fmt: skip
        material_derivatives(plain, plain.terms[0].derivations[0].source, "bend_damping")
    with pytest.raises(ValueError, match=r"^derived_parameters: StrandMaterial has no field 'stiffness'; it has "
                                         r"density, radius"):  # fmt: skip
        material_derivatives(plain, MATERIAL.replace(bend_damping=0.0), "stiffness")
    balanced = pt.strands(_curves(), MATERIAL, sag_free=True, fixed_root_points=3)
    with pytest.raises(ValueError, match=r"sag_free balanced depends on it"):
        material_derivatives(balanced, MATERIAL, "young_modulus")
    assert material_derivatives(balanced, MATERIAL, "damping_ratio")  # statics do not depend on it


def test_a_system_balanced_after_it_was_built_refuses_the_fields_of_its_rest_shape():
    """A scene's ``[hair] sag_free = true`` balances the system after the strands were built: the same refusals."""
    system = pt.strands(_curves(), MATERIAL, fixed_root_points=3).system()
    system.add(pt.Gravity())
    assert system.derived_parameters(MATERIAL, "young_modulus")  # differentiable before the balance
    pt.sag_free(system)
    for field in ("young_modulus", "density", "radius", "shear_modulus"):
        with pytest.raises(ValueError, match=rf"StrandMaterial.{field}: the rest shape that sag_free balanced"):
            system.derived_parameters(MATERIAL, field)
    assert system.derived_parameters(MATERIAL, "damping_ratio")
    assert system.derived_parameters(MATERIAL, "bend_damping")


def test_replace_names_a_field_that_is_not():
    with pytest.raises(ValueError, match=r"^StrandMaterial.replace: no field 'E'; the fields are density, "):
        MATERIAL.replace(E=1.0)
