# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The roles' contract: docs/roles.md holds the generated table, and the inputs a role needs
follow its parameters."""

from pathlib import Path

from halfev_ros import contract

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- roles-table: begin -->\n", "<!-- roles-table: end -->"


def test_docs_hold_the_generated_roles_table():
    text = (ROOT / "docs" / "roles.md").read_text(encoding="utf-8")
    table = text.split(BEGIN, 1)[1].split(END, 1)[0]
    assert table.strip() == contract.roles_table().strip(), (
        "docs/roles.md: paste halfev_ros.contract.roles_table() between the markers")


def test_speed_pi_with_vehicle_feedback_needs_vehicle_speed_and_speed_ref_only():
    assert contract.needed_inputs("speed_pi", {"feedback": "vehicle"}) == (
        "vehicle_speed", "speed_ref")
    assert contract.needed_inputs("speed_pi", {"feedback": "wheel"}) == (
        "wheel_speed", "speed_ref")
    assert contract.readers("wheel_speed", {"feedback": "vehicle"}) == ()
    assert contract.readers("vehicle_speed", {"feedback": "vehicle"}) == ("speed_pi",)


def test_readers_follow_overlap_traction_and_an_external_driver():
    assert contract.readers("phase_currents", {"overlap": True}) == ("current_pi", "commutation")
    assert contract.readers("phase_currents") == ("current_pi",)
    both = {"feedback": "vehicle", "traction": True}
    assert contract.readers("wheel_speed", both) == ("traction",)
    assert contract.readers("current_ref", both) == ("traction",)
    # our speed_pi reads it too (anti-windup); a speed_pi of the user's need not
    assert contract.readers("traction_ref", both) == ("speed_pi", "current_pi")
    assert contract.readers("traction_ref", both, external=("speed_pi",)) == ("current_pi",)
    assert contract.readers("plant_state", both) == ("traction",)
    assert contract.readers("plant_state", both, external=("traction",)) == ()
    assert contract.readers("wheel_state") == ("driver",)
    assert contract.readers("wheel_state", external=("driver",)) == ()
    assert contract.readers("gates") == ("plant",)


def test_every_role_topic_is_in_the_topic_contract_and_each_output_has_one_role():
    for role in contract.ROLES.values():
        for topic in role.inputs + role.outputs:
            assert topic in contract.TOPIC_BY_NAME
        for settings in ({}, {"feedback": "vehicle", "overlap": True, "traction": True}):
            assert set(contract.needed_inputs(role.name, settings)) <= set(role.inputs)
    outputs = [t for r in contract.ROLES.values() for t in r.outputs]
    assert len(outputs) == len(set(outputs))
    assert contract.producer_role("current_ref") == "speed_pi"
    assert contract.producer_role("hall") is None
