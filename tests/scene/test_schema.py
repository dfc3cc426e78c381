"""One source per setting: the settings dataclasses that consume scene tables (the conductivity,
the DEM, a mesh motion, the heat transfer) take each key's name and default from its Key in
scene.schema, and a table with nothing set builds the same settings as the dataclass's defaults."""

import dataclasses

import pytest

from granucond_fmu.dem.engine import DEMSettings
from granucond_fmu.dem.walls import MeshMotion
from granucond_fmu.scene import parse_scene, schema
from granucond_fmu.scene.model import ConductivitySettings
from granucond_fmu.scene.settings import SCENE_KEY, key_fields, settings_of
from granucond_fmu.thermal.conduction import HeatSettings
from tests.support import scene_text

# each consumer and the tables whose keys it holds
CONSUMERS = {
    ConductivitySettings: (schema.ELECTRICAL_CONDUCTIVITY,),
    DEMSettings: (schema.SIMULATION,),
    MeshMotion: (schema.MOTION,),
    HeatSettings: (schema.HEAT_TRANSFER, schema.ELECTRICAL_CONDUCTIVITY),
}


def _empty(table, **required):
    """A table with only its required keys, as check_table returns it (defaults filled in)."""
    return schema.check_table(required, table, table="t", index=None,
                              src=schema.SourceText(None, None))


@pytest.mark.parametrize("cls", list(CONSUMERS), ids=lambda c: c.__name__)
def test_every_scene_key_field_has_the_schemas_name_and_default(cls):
    tied = key_fields(cls)
    assert tied, f"{cls.__name__} holds no scene key"
    for f, key in tied:
        table = f.metadata["table"]
        assert any(table is t for t in CONSUMERS[cls]), f"{cls.__name__}.{f.name}"
        # the field is named as its key: one spelling from the file to the code
        assert table.get(f.name) is key, f"{cls.__name__}.{f.name} is no key of its table"
        if key.required:
            continue  # the schema has no default; the dataclass may have its own (MeshMotion kind)
        convert = f.metadata["convert"]
        want = key.default if convert is None or key.default is None else convert(key.default)
        # exact: the same value and type (io.state_file's scene hash leaves out a field at its
        # default by comparing both)
        assert f.default == want and type(f.default) is type(want), \
            f"{cls.__name__}.{f.name} = {f.default!r}, the schema's default {key.default!r}"


@pytest.mark.parametrize("cls", list(CONSUMERS), ids=lambda c: c.__name__)
def test_no_default_of_a_scene_key_is_written_a_second_time(cls):
    """A field named as a key of a table the dataclass consumes is that key (scene_key): a plain
    field with a literal default beside the Key's would be a second source of the default."""
    for f in dataclasses.fields(cls):
        if any(f.name in t for t in CONSUMERS[cls]):
            assert SCENE_KEY in f.metadata, \
                f"{cls.__name__}.{f.name} writes its own default; declare it with scene_key"


def test_conductivity_settings_hold_every_key_of_their_table_required_first():
    names = [f.name for f in dataclasses.fields(ConductivitySettings)]
    table = schema.ELECTRICAL_CONDUCTIVITY
    assert sorted(names) == sorted(table)
    assert names == [k for k in table if table[k].required] + \
        [k for k in table if not table[k].required]


def test_tables_with_nothing_set_build_the_dataclass_defaults():
    assert DEMSettings.from_table(_empty(schema.SIMULATION, duration=1.0)) == DEMSettings()
    motion = _empty(schema.MOTION, kind="fixed")
    assert MeshMotion.from_table(motion) == MeshMotion()
    cond = _empty(schema.ELECTRICAL_CONDUCTIVITY, meshes=["a", "b"])
    assert ConductivitySettings(**cond) == ConductivitySettings(meshes=["a", "b"])


def test_from_table_carries_every_set_key_under_its_name():
    sim = _empty(schema.SIMULATION, duration=1.0, timestep=2e-6, timestep_fraction=0.05,
                 gravity=[0, 0, -1], skin=1e-5, periodic=[True, False, False],
                 box_lo=[0, 0, 0], box_hi=[1, 1, 1], tsuji="polynomial")
    s = DEMSettings.from_table(sim, sort=False)
    assert (s.timestep, s.timestep_fraction, s.skin, s.tsuji, s.sort) == \
        (2e-6, 0.05, 1e-5, "polynomial", False)
    # the vectors become tuples, as the engines' settings have always held them
    assert s.gravity == (0.0, 0.0, -1.0) and s.periodic == (True, False, False)
    assert s.box_lo == (0.0, 0.0, 0.0) and s.box_hi == (1.0, 1.0, 1.0)
    m = MeshMotion.from_table(_empty(schema.MOTION, kind="rotation", axis=[0, 1, 0],
                                     angular_velocity=3.0, center=[1, 2, 3], start=0.5))
    assert (m.kind, m.axis, m.angular_velocity, m.center) == \
        ("rotation", (0.0, 1.0, 0.0), 3.0, (1.0, 2.0, 3.0))


def test_heat_settings_of_a_scene_take_both_tables_and_the_baths():
    sc = parse_scene(scene_text(conductivity='contact_area = "hertz"\n'
                                             'use_heat_conduction_area = "no"'))
    h = HeatSettings.from_scene(sc)
    assert h.initial_temperature == sc.heat_transfer["initial_temperature"]
    assert h.interval == 10  # support.scene_text: heat every 10 DEM steps
    assert (h.contact_area, h.use_heat_conduction_area) == ("hertz", False)
    assert h.mesh_temperature == {"floor": 293.15}


def test_settings_of_refuses_a_second_default():
    with pytest.raises(ValueError, match="the schema's"):
        from granucond_fmu.scene.settings import scene_key

        scene_key(schema.SIMULATION, "timestep_fraction", default=0.2)
    made = settings_of({"b": schema.Key("int", 3, "[-]"), "a": schema.required("str", "name")})
    assert [f.name for f in dataclasses.fields(made(type("X", (), {})))] == ["a", "b"]
