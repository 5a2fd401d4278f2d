"""``.. potentia-scene-keys::`` writes every table and key of the scene schema, with its default and unit."""

from __future__ import annotations

import pytest
from potentia_sphinx import scene_keys
from rst import parse

from potentia.scenes import schema


def field_tables():
    """Every table of Fields that schema.py defines (a new one must be documented too)."""
    return {name: value for name, value in vars(schema).items()
            if isinstance(value, dict) and value and all(isinstance(v, schema.Field) for v in value.values())}  # fmt: skip


def test_every_table_of_the_schema_is_written():
    written = [fields for _, _, fields in scene_keys.tables().values()]
    for name, fields in field_tables().items():
        assert any(fields is w for w in written), f"schema.{name} is not in the scene reference"
    for name, fields in schema.SCHEMA.items():
        assert any(fields is w for w in written), f"[{name}] is not in the scene reference"


def test_every_key_has_a_row_with_its_unit_and_doc():
    text = "\n".join(scene_keys.scene_keys_rst())
    for _, _, fields in scene_keys.tables().values():
        rows = "\n".join(scene_keys.table_lines(fields))
        for key, fld in fields.items():
            assert f"* - ``{key}``" in rows
            assert scene_keys.escape(fld.doc) in rows
            if fld.unit:
                assert scene_keys.escape(fld.unit) in rows
    for term in schema.TERM_TYPES:
        assert f":class:`~potentia.{term}`" in text


def test_defaults_are_shown_as_toml_writes_them():
    sim = schema.SCHEMA["simulation"]
    assert scene_keys.shown_default(sim["dt"]) == "``0.00416667``"  # 1/240 s
    assert scene_keys.shown_default(sim["integrator"]) == '``"implicit_euler"``'
    assert scene_keys.shown_default(sim["gravity"]) == "``[0.0, 0.0, -9.81]``"
    assert scene_keys.shown_default(schema.SCHEMA["hair"]["sag_free"]) == "``false``"
    assert scene_keys.shown_default(schema.SCHEMA["particles"]["positions"]) == "required"
    assert scene_keys.shown_default(schema.SCHEMA["hair"]["points"]) == "``16``"
    rows = "\n".join(scene_keys.table_lines(sim))
    for choice in sim["integrator"].choices:
        assert f'``"{choice}"``' in rows


def test_the_text_is_valid_restructuredtext():
    tree = parse(scene_keys.scene_keys_rst())
    titles = [t.astext() for t in tree.findall(lambda n: n.tagname == "title")]
    assert "[simulation]" in titles and "[[drives]]" in titles and "[[terms]]" in titles
    parse(scene_keys.scene_keys_rst(["material", "terms"]))


def test_the_built_in_scenes_are_listed_with_their_descriptions():
    from potentia.scenes import builtin_names

    lines = scene_keys.scene_keys_rst(["builtins"])
    text = "\n".join(lines)
    for name in builtin_names():
        assert f"* - ``{name}``" in text
    assert "a 1.2 m rope of 40 particles" in text
    parse(lines)


def test_an_unknown_table_is_refused_naming_it():
    with pytest.raises(ValueError, match="unknown table 'simulations'"):
        scene_keys.scene_keys_rst(["simulations"])
