"""The registry of the parameter tree's optional parts (physics.params.PARTS) is consistent
with the tree: each part is a field of Params defaulting to its class, every range it declares
names one of its leaves, and it describes every one of its keys."""

import dataclasses

from jaxquad.physics.keys import describe_keys
from jaxquad.physics.param_base import leaf_paths
from jaxquad.physics.params import PARTS, Params
from jaxquad.sim.features import FEATURES


def test_every_part_is_a_field_of_params_defaulting_to_its_class():
    fields = {f.name: f for f in dataclasses.fields(Params)}
    assert len({p.field for p in PARTS}) == len(PARTS)
    for part in PARTS:
        assert part.field in fields
        assert getattr(Params(), part.field) == part.cls()
    # in the tree's order
    order = [f for f in fields if f in {p.field for p in PARTS}]
    assert [p.field for p in PARTS] == order


def test_every_range_a_part_declares_names_one_of_its_leaves():
    leaves = set(leaf_paths(Params()))
    for part in PARTS:
        for below in part.ranges:
            assert f"{part.field}.{below}" in leaves, (part.field, below)


def test_every_key_of_a_part_is_described_and_every_flag_is_a_feature():
    table = describe_keys()
    for part in PARTS:
        rows = table[table["key"].str.startswith(part.field + ".")]
        assert len(rows) == len(leaf_paths(getattr(Params(), part.field)))
        assert (rows["unit"] != "").all() and (rows["meaning"] != "").all()
        for feature in part.features:
            assert FEATURES[feature.flag] == (feature.uses, feature.prefixes)
