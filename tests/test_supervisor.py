"""The supervisor of seed 000 Eqs. 10-12 on a hand-made optimum, and its libFAUDES checks."""

from __future__ import annotations

import faudes
import pytest

from terrainctl.core.supervisor import Supervisor, build_supervisor, state_name
from terrainctl.core.supervisor_des import (
    STEP,
    forbidden_uncontrollable,
    plant_generator,
    properties,
    spec_generator,
    supervisor_generator,
    synthesise,
)
from terrainctl.core.terrains import ABBREV
from terrainctl.errors import ConfigError

# 0.6: grit, wooden_boards (2); 0.7: artificial_grass, rocks, pvc_tiles (3);
# 0.8: sand, pebbles, carpet_tiles (3) — 0.7 and 0.8 tie on size, the faster 0.8 is the default
OPTIMUM = {
    "grit": 0.6,
    "wooden_boards": 0.6,
    "artificial_grass": 0.7,
    "rocks": 0.7,
    "pvc_tiles": 0.7,
    "sand": 0.8,
    "pebbles": 0.8,
    "carpet_tiles": 0.8,
}
STATES = ["V08", "V07", "V06"]
GROUPED_EVENTS = ["ag", "grt", "nt", "pcv", "roc", "wd"]
GROUPED_TARGET = {"ag": "V07", "grt": "V06", "nt": "V08", "pcv": "V07", "roc": "V07", "wd": "V06"}


@pytest.fixture
def grouped() -> Supervisor:
    return build_supervisor(OPTIMUM, events="grouped", abbrev=ABBREV)


def test_state_names() -> None:
    assert state_name(0.8) == "V08"
    assert state_name(0.6) == "V06"
    assert state_name(0.75) == "V075"


def test_grouped_supervisor_is_the_seeds_eq12(grouped: Supervisor) -> None:
    assert grouped.events == GROUPED_EVENTS
    assert grouped.target == GROUPED_TARGET
    assert grouped.states == STATES
    assert grouped.speed == {"V08": 0.8, "V07": 0.7, "V06": 0.6}
    assert grouped.initial == "V08"
    assert grouped.marked == STATES
    assert grouped.terrain_event == {
        "artificial_grass": "ag",
        "carpet_tiles": "nt",
        "grit": "grt",
        "pebbles": "nt",
        "pvc_tiles": "pcv",
        "rocks": "roc",
        "sand": "nt",
        "wooden_boards": "wd",
    }
    transitions = grouped.transitions()
    assert len(transitions) == 18  # 3 states × 6 events: f is total
    assert {(x, e) for x, e, _ in transitions} == {(x, e) for x in STATES for e in GROUPED_EVENTS}
    assert all(to == GROUPED_TARGET[e] for _, e, to in transitions)


def test_per_class_supervisor_has_one_event_per_terrain() -> None:
    sup = build_supervisor(OPTIMUM, events="per-class", abbrev=ABBREV, initial="V06")
    assert sup.events == sorted(ABBREV[t] for t in OPTIMUM)
    assert len(sup.events) == 8
    assert sup.terrain_event == {t: ABBREV[t] for t in OPTIMUM}
    assert sup.target == {ABBREV[t]: state_name(v) for t, v in OPTIMUM.items()}
    assert sup.initial == "V06"
    assert len(sup.transitions()) == 3 * 8


def test_per_class_without_abbreviations_uses_the_terrain_names() -> None:
    sup = build_supervisor({"sand": 0.8, "rocks": 0.6})
    assert sup.events == ["rocks", "sand"]
    assert sup.target == {"rocks": "V06", "sand": "V08"}
    # one terrain per speed: the tie on size goes to the faster speed
    assert sup.initial == "V08"


def test_unknown_initial_state_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="'V05'"):
        build_supervisor(OPTIMUM, events="grouped", abbrev=ABBREV, initial="V05")


def test_unknown_events_mode_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="^events 'by-colour': unknown") as caught:
        build_supervisor(OPTIMUM, events="by-colour", abbrev=ABBREV)
    assert caught.value.param == "events"


def test_empty_optimum_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="no terrains"):
        build_supervisor({})


def test_step_goes_to_the_terrains_speed_from_any_state(grouped: Supervisor) -> None:
    for state in STATES:
        assert grouped.step(state, "grit") == "V06"
        assert grouped.step(state, "rocks") == "V07"
        assert grouped.step(state, "sand") == "V08"


def test_generators_sizes(grouped: Supervisor) -> None:
    s = supervisor_generator(grouped)
    assert s.Size() == 3
    assert s.TransRelSize() == 18
    plant = plant_generator(grouped)
    # per state: 6 terrain self-loops + 3 set_<state> commands
    assert plant.Size() == 3
    assert plant.TransRelSize() == 3 * (6 + 3)
    assert plant_generator(grouped, step_event=True).TransRelSize() == 3 * (6 + 3 + 1)
    spec = spec_generator(grouped)
    assert spec.Size() == 9
    assert spec.TransRelSize() == 60


def test_synthesis_without_step_event(grouped: Supervisor) -> None:
    result = synthesise(grouped)
    checks = result.checks
    assert checks["supervisor"] == {
        "deterministic": True,
        "accessible": True,
        "coaccessible": True,
        "trim": True,
        "nonblocking": True,
    }
    assert checks["spec_controllable"] is True
    assert checks["spec_nonblocking"] is True
    # 3 current × 3 required speeds
    assert checks["supremal_states"] == 9
    # hand count: each of the 9 current@required states has one transition per terrain
    # event (6 × 9 = 54), and the 6 states where current != required one set_<required>
    # command each (6): 54 + 6 = 60
    assert checks["supremal_transitions"] == 60
    assert checks["supremal_empty"] is False
    assert checks["supremal_nonblocking"] is True
    assert checks["spec_equals_supremal"] is True
    assert result.explanation == ""
    assert result.forbidden == []


def test_synthesis_with_step_event_is_empty(grouped: Supervisor) -> None:
    result = synthesise(grouped, step_event=True)
    checks = result.checks
    assert checks["spec_controllable"] is False
    assert checks["supremal_empty"] is True
    assert checks["supremal_states"] == 0
    assert checks["supremal_transitions"] == 0
    assert checks["spec_equals_supremal"] is False
    assert "step" in result.explanation
    assert "empty" in result.explanation
    wrong = {f"{c}@{r}" for c in STATES for r in STATES if c != r}
    assert len(wrong) == 6
    assert sorted(result.forbidden) == sorted((x, STEP) for x in wrong)


def test_forbidden_uncontrollable_without_step_is_empty(grouped: Supervisor) -> None:
    assert forbidden_uncontrollable(grouped, step_event=False) == []
    forbidden = forbidden_uncontrollable(grouped, step_event=True)
    assert {e for _, e in forbidden} == {"step"}
    assert {x for x, _ in forbidden} == {
        "V08@V07",
        "V08@V06",
        "V07@V08",
        "V07@V06",
        "V06@V08",
        "V06@V07",
    }


def test_faudes_detects_non_determinism() -> None:
    gen = faudes.Generator()
    gen.InsEvent("a")
    for state in ("x", "y", "z"):
        gen.InsState(state)
    gen.SetTransition("x", "a", "y")
    gen.SetTransition("x", "a", "z")  # two a-transitions out of x
    gen.SetInitState("x")
    gen.SetMarkedState("y")
    gen.SetMarkedState("z")
    checks = properties(gen)
    assert checks["deterministic"] is False
    assert checks["nonblocking"] is True


def test_faudes_detects_blocking() -> None:
    gen = faudes.Generator()
    gen.InsEvent("a")
    gen.InsEvent("b")
    gen.InsState("x")
    gen.InsState("sink")
    gen.SetTransition("x", "a", "x")
    gen.SetTransition("x", "b", "sink")  # an unmarked state with no way out
    gen.SetInitState("x")
    gen.SetMarkedState("x")
    checks = properties(gen)
    assert checks["deterministic"] is True
    assert checks["accessible"] is True
    assert checks["coaccessible"] is False
    assert checks["trim"] is False
    assert checks["nonblocking"] is False
