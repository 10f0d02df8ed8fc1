"""The Structure value: one numbering of hinges (from 0, wing by wing) for every reader, carried
by the manifest, and the start state built once."""

from __future__ import annotations

import json

import pytest

from solardeploy.modeling.config import load_config_for
from solardeploy.modeling.structure import Structure
from solardeploy.runtime.model_store import COMMITTED_TREE


def test_two_wings_number_their_hinges_wing_by_wing():
    s = Structure.of(load_config_for(wings=2, panels=2))
    assert (s.n_hinges, s.hinges_per_wing, s.root_hinges) == (6, 3, (0, 3))
    assert list(s.hinges(1)) == [3, 4, 5] and s.wing_of(4) == 1 and s.in_wing(4) == 1
    assert s.label(0) == "hinge 0 (wing 1 bus-yoke)" and s.label(5) == "hinge 5 (wing 2 panel 1-panel 2)"
    # a list of hinges of the second wing names that wing (the diagnosis once named wing 1's bodies)
    assert s.hinge_list([3, 5]) == "hinges 3 (wing 2 bus-yoke), 5 (wing 2 panel 1-panel 2)"
    assert s.description == "two 2-panel solar array wings"
    with pytest.raises(ValueError, match="hinge index 6: allowed 0 to 5"):
        s.label(6)


def test_the_manifest_carries_the_structure_it_was_generated_for():
    entry = json.loads((COMMITTED_TREE / "manifest.json").read_text())["models"]["array3_stribeck"]
    s = Structure.from_entry(entry)
    assert s == Structure.of(load_config_for()) == Structure(1, 3, False)
    assert entry["structure"]["hinge_names"] == entry["hinge_names"] == list(s.hinge_names)
    assert entry["structure"]["wing_hinges"] == [[0, 4]]
    legacy = {k: v for k, v in entry.items() if k != "structure"}  # a tree generated before it
    assert Structure.from_entry(legacy) == s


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
