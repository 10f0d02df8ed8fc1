"""The Structure value: one numbering of hinges (from 0, wing by wing) for every reader, carried
by the manifest, and the start state built once."""

from __future__ import annotations

import json

import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.modeling.model_spec import ManifestDisagreementError, ModelSpec
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.model_store import COMMITTED_TREE


def test_two_wings_number_their_hinges_wing_by_wing():
    s = load_config_for(wings=2, panels=2).structure
    assert (s.n_hinges, s.hinges_per_wing, s.root_hinges) == (6, 3, (0, 3))
    assert list(s.hinges(1)) == [3, 4, 5] and s.wing_of(4) == 1 and s.in_wing(4) == 1
    assert s.label(0) == "hinge 0 (wing 1 bus-yoke)" and s.label(5) == "hinge 5 (wing 2 panel 1-panel 2)"
    # a list of hinges of the second wing names that wing (the diagnosis once named wing 1's bodies)
    assert s.hinge_list([3, 5]) == "hinges 3 (wing 2 bus-yoke), 5 (wing 2 panel 1-panel 2)"
    assert s.description == "two 2-panel solar array wings"
    with pytest.raises(ValueError, match="hinge index 6: allowed 0 to 5"):
        s.label(6)


def test_the_manifest_records_the_model_once_and_it_round_trips():
    """The committed entry's ``structure`` is the model value (to_entry of the configuration's), read
    back equal; the entry names the model nowhere else."""
    for name, entry in json.loads((COMMITTED_TREE / "manifest.json").read_text())["models"].items():
        spec = ModelSpec.from_entry(entry, name)
        law = name.split("_", 1)[1]
        assert spec == load_config_for(None, 3, law).model_spec == ModelSpec.of(1, 3, law)
        assert entry["structure"] == spec.to_entry() and spec.model_name == name
        assert ModelSpec.from_entry(json.loads(json.dumps(entry)), name) == spec
        assert not {"hinges", "wings", "fixed_base", "hinge_names", "panels", "friction_law"} & set(entry)
        assert entry["structure"]["hinge_names"] == list(spec.structure.hinge_names)
        assert entry["structure"]["wing_hinges"] == [[0, 4]]


@pytest.mark.parametrize("spec", [ModelSpec.of(2, 2, "lugre"), ModelSpec.of(1, 3, "torque", True),
                                  ModelSpec.of(1, 2, "stribeck", flex_joints=2, root_fitting=True)])
def test_every_model_value_round_trips_through_its_entry(spec):
    layout = spec.layout
    entry = {"structure": spec.to_entry(), "state": [{"name": n} for n in layout.names()],
             "state_blocks": {b.name: {"start": b.start, "stop": b.stop} for b in layout.blocks()}}
    assert ModelSpec.from_entry(json.loads(json.dumps(entry)), spec.model_name) == spec


@pytest.mark.parametrize(("change", "named"), [
    (lambda e: e["structure"].update(hinges=5), "hinges"),
    (lambda e: e["structure"].update(hinge_names=["hinge 0 (bus-yoke)"]), "hinge_names"),
    (lambda e: e["structure"].update(friction_law="lugre"), "name"),
    (lambda e: e["state"].pop(), "state"),
    (lambda e: e["state_blocks"]["theta"].update(stop=3), "state_blocks"),
    (lambda e: e["structure"].pop("friction_law"), "is not a model"),
])
def test_a_manifest_entry_that_disagrees_with_itself_is_refused(change, named):
    entry = json.loads((COMMITTED_TREE / "manifest.json").read_text())["models"]["array3_stribeck"]
    change(entry)
    with pytest.raises(ManifestDisagreementError, match=named):
        ModelSpec.from_entry(entry, "array3_stribeck")


def test_a_tree_whose_manifest_disagrees_with_itself_is_not_loaded(tmp_path):
    """The runtime refuses it (ModelFilesError naming the disagreement), it never loads half a model."""
    import shutil

    from solardeploy.runtime.model_store import ModelFilesError, read_tree

    tree = tmp_path / "tree"
    shutil.copytree(COMMITTED_TREE, tree, ignore=shutil.ignore_patterns("__pycache__"))
    manifest = json.loads((tree / "manifest.json").read_text())
    manifest["models"]["array3_stribeck"]["structure"]["panels_per_wing"] = 2
    (tree / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelFilesError, match=r"structure disagrees with its .*hinges"):
        read_tree(tree, "array3_stribeck")


def test_the_start_state_is_at_rest_with_identity_attitude():
    s = Structure(1, 1)
    blocks = {"r": (0, 3), "quat": (3, 7), "theta": (7, 9), "v": (9, 12), "omega": (12, 15),
              "theta_dot": (15, 17), "z": (17, 17)}
    assert s.start_state(blocks, [0.1, 0.2]) == [0.0] * 3 + [1.0, 0, 0, 0] + [0.1, 0.2] + [0.0] * 8
    clamped = Structure(1, 1, fixed_base=True)
    blocks = {"r": (0, 0), "quat": (0, 0), "theta": (0, 2), "v": (2, 2), "omega": (2, 2),
              "theta_dot": (2, 4), "z": (4, 4)}
    assert clamped.start_state(blocks, [0.1, 0.2]) == [0.1, 0.2, 0.0, 0.0]  # no quaternion to set
    with pytest.raises(ValueError, match="3 given for 2 hinges"):
        s.start_state(blocks, [0.0, 0.0, 0.0])
