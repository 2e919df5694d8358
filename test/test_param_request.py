"""plan_request: what a node takes of one SetParameters request, on plain values."""

from __future__ import annotations

import array

import pytest

from quad_mrp_control.core.param_request import plan_request

pytestmark = pytest.mark.core

DECLARED = {
    "controller.k_p": (0.5, False),
    "controller.M_v": (4.0, False),
    "world_frame": ("world", True),
    "vehicle.torque_max": (array.array("d", [1.0, 1.0, 0.5]), False),
    "control_rate": (0.0, True),
}


def test_a_request_is_one_batch_with_the_last_value_of_a_name_given_twice():
    plan = plan_request([("controller.k_p", 0.7), ("controller.M_v", 5.0), ("controller.k_p", 0.8)], DECLARED)
    assert plan.refused is None
    assert plan.outcomes == ("batch", "batch", "batch")
    assert plan.batch == (1, 2)  # M_v, then the last k_p


def test_more_entries_than_the_node_has_parameters_is_refused_by_size():
    plan = plan_request([("controller.k_p", 0.7)] * 1000, DECLARED)
    assert plan.refused is not None and "1000" in plan.refused and "5" in plan.refused
    assert plan.batch == ()


def test_a_read_only_parameter_at_its_value_is_a_no_op_and_another_value_is_refused():
    plan = plan_request(
        [("world_frame", "world"), ("control_rate", 100.0), ("controller.k_p", 0.6)], DECLARED
    )
    assert plan.outcomes[0] == "noop"
    assert "read-only" in plan.outcomes[1] and "control_rate" in plan.outcomes[1]
    assert plan.outcomes[2] == "batch" and plan.batch == (2,)


def test_an_undeclared_name_is_refused_by_name_and_the_rest_is_taken():
    plan = plan_request([("controller.k_q", 1.0), ("controller.k_p", 0.6)], DECLARED)
    assert "controller.k_q" in plan.outcomes[0] and "not declared" in plan.outcomes[0]
    assert plan.batch == (1,)


def test_an_array_value_compares_by_its_elements():
    plan = plan_request([("world_frame", "world")], {"world_frame": ("world", True)})
    assert plan.outcomes == ("noop",)
    ro = {"v": (array.array("d", [1.0, 2.0]), True)}
    assert plan_request([("v", [1.0, 2.0])], ro).outcomes == ("noop",)
    assert "read-only" in plan_request([("v", [1.0, 3.0])], ro).outcomes[0]


def test_an_entry_of_another_type_is_refused_naming_both_types():
    declared = {"controller.k_p": (0.5, False, "DOUBLE"), "free": (1, False, None)}
    plan = plan_request([("controller.k_p", 1, "INTEGER"), ("free", "x", "STRING")], declared)
    assert (
        "controller.k_p" in plan.outcomes[0]
        and "DOUBLE" in plan.outcomes[0]
        and "INTEGER" in plan.outcomes[0]
    )
    assert plan.outcomes[1] == "batch"


def test_list_names_answers_prefixes_and_depths_as_list_parameters_does():
    from quad_mrp_control.core.param_request import list_names

    names = ["a", "b.c", "b.d.e", "bb.f"]
    assert list_names(names, [], 0) == (names, ["b", "b.d", "bb"])  # everything
    assert list_names(names, [], 1) == (["a"], [])  # depth 1: no separator
    assert list_names(names, ["b"], 0) == (["b.c", "b.d.e"], ["b", "b.d"])  # not "bb"
    assert list_names(names, ["b"], 1) == (["b.c"], ["b"])
    assert list_names(names, ["b.c"], 1) == (["b.c"], ["b"])  # a name is its own prefix
    assert list_names(names, ["x"], 0) == ([], [])
    with pytest.raises(ValueError, match="depth = -1"):
        list_names(names, [], -1)
