"""The supervisor as a Discrete Event System, checked and synthesised with libFAUDES.

Three automata (``faudes`` generators):

- **S**, the hand-built supervisor of seed 000 Eqs. 10–12 (terrain events only);
- the **plant** G: the terrain changes on its own (terrain events *uncontrollable*), the gait
  actuator takes speed commands ``set_<state>`` (*controllable*); optionally the robot's
  steps as one more uncontrollable event ``step``;
- the **specification** H, "the gait speed matches the current terrain's optimum": states
  ``<current>@<required>``, marked where they agree; a command is allowed only towards the
  required speed; a ``step`` (when modelled) only at the right speed. H is S written over
  the plant's alphabet: a terrain event moves the requirement, the command follows.

``SupCon(G, H)`` is the supremal controllable sublanguage; :func:`synthesise` reports whether
H is controllable and nonblocking and whether it equals the supremal supervisor, and names
the (state, uncontrollable event) pairs H forbids when it is not — the known trap: an
uncontrollable ``step`` forbidden while the speed is still wrong makes the supremal
supervisor empty, because terrain changes (also uncontrollable) reach those states.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from terrainctl.core.supervisor import Supervisor

STEP = "step"


def _command(state: str) -> str:
    return f"set_{state}"


def _spec_state(current: str, required: str) -> str:
    return f"{current}@{required}"


def _generator(
    name: str,
    states: list[str],
    events: dict[str, bool],
    transitions: list[tuple[str, str, str]],
    initial: str,
    marked: list[str],
) -> Any:
    """A faudes System; ``events`` maps each event to whether it is controllable."""
    import faudes

    gen = faudes.System()
    gen.Name(name)
    for event, controllable in events.items():
        if controllable:
            gen.InsControllableEvent(event)
        else:
            gen.InsUncontrollableEvent(event)
    for state in states:
        gen.InsState(state)
    for x1, event, x2 in transitions:
        gen.SetTransition(x1, event, x2)
    gen.SetInitState(initial)
    for state in marked:
        gen.SetMarkedState(state)
    return gen


def supervisor_generator(sup: Supervisor) -> Any:
    """S itself: states = speeds, events = terrain events (uncontrollable), all marked."""
    return _generator(
        "S",
        sup.states,
        dict.fromkeys(sup.events, False),
        sup.transitions(),
        sup.initial,
        sup.marked,
    )


def plant_generator(sup: Supervisor, *, step_event: bool = False) -> Any:
    """G: terrain events and ``step`` self-loop anywhere; ``set_X`` moves the gait to X."""
    events = dict.fromkeys(sup.events, False) | {_command(x): True for x in sup.states}
    if step_event:
        events[STEP] = False
    transitions = []
    for x in sup.states:
        transitions += [(x, e, x) for e in sup.events]
        transitions += [(x, _command(y), y) for y in sup.states]
        if step_event:
            transitions.append((x, STEP, x))
    return _generator("G", sup.states, events, transitions, sup.initial, sup.states)


def _spec_transitions(sup: Supervisor, step_event: bool) -> list[tuple[str, str, str]]:
    transitions = []
    for current in sup.states:
        for required in sup.states:
            here = _spec_state(current, required)
            for e in sup.events:
                transitions.append((here, e, _spec_state(current, sup.target[e])))
            if current != required:
                transitions.append((here, _command(required), _spec_state(required, required)))
            elif step_event:
                transitions.append((here, STEP, here))
    return transitions


def spec_generator(sup: Supervisor, *, step_event: bool = False) -> Any:
    """H over G's alphabet: ``current@required`` states, marked where they agree."""
    states = [_spec_state(c, r) for c in sup.states for r in sup.states]
    events = dict.fromkeys(sup.events, False) | {_command(x): True for x in sup.states}
    if step_event:
        events[STEP] = False
    marked = [_spec_state(x, x) for x in sup.states]
    start = _spec_state(sup.initial, sup.initial)
    return _generator("H", states, events, _spec_transitions(sup, step_event), start, marked)


def properties(gen: Any) -> dict[str, bool]:
    """faudes' verdicts: deterministic, accessible, coaccessible, trim, nonblocking."""
    import faudes

    return {
        "deterministic": bool(faudes.IsDeterministic(gen)),
        "accessible": bool(faudes.IsAccessible(gen)),
        "coaccessible": bool(faudes.IsCoaccessible(gen)),
        "trim": bool(faudes.IsTrim(gen)),
        "nonblocking": bool(faudes.IsNonblocking(gen)),
    }


@dataclass
class Synthesis:
    """The DES models, faudes' verdicts on them, and the supremal supervisor."""

    supervisor: Any
    plant: Any
    spec: Any
    supremal: Any
    checks: dict[str, Any] = field(default_factory=dict)
    forbidden: list[tuple[str, str]] = field(default_factory=list)
    explanation: str = ""


def forbidden_uncontrollable(sup: Supervisor, *, step_event: bool) -> list[tuple[str, str]]:
    """(H state, uncontrollable event) pairs the plant allows but H forbids."""
    uncontrollable = [*sup.events, *([STEP] if step_event else [])]
    allowed = {(x1, e) for x1, e, _ in _spec_transitions(sup, step_event)}
    return [
        (_spec_state(c, r), u)
        for c in sup.states
        for r in sup.states
        for u in uncontrollable
        if (_spec_state(c, r), u) not in allowed
    ]


def synthesise(sup: Supervisor, *, step_event: bool = False) -> Synthesis:
    """Check S, build G and H, compute SupCon(G, H) and compare it with H."""
    import faudes

    s_gen = supervisor_generator(sup)
    plant = plant_generator(sup, step_event=step_event)
    spec = spec_generator(sup, step_event=step_event)
    supremal = faudes.System()
    faudes.SupCon(plant, spec, supremal)
    closed_loop = faudes.System()
    faudes.Parallel(plant, spec, closed_loop)
    empty = supremal.Size() == 0
    result = Synthesis(s_gen, plant, spec, supremal)
    result.checks = {
        "supervisor": properties(s_gen),
        "spec_controllable": bool(faudes.IsControllable(plant, spec)),
        "spec_nonblocking": bool(faudes.IsNonblocking(closed_loop)),
        "supremal_states": int(supremal.Size()),
        "supremal_transitions": int(supremal.TransRelSize()),
        "supremal_empty": empty,
        "supremal_nonblocking": bool(faudes.IsNonblocking(supremal)) if not empty else False,
        "spec_equals_supremal": bool(faudes.LanguageEquality(supremal, closed_loop)),
    }
    if not result.checks["spec_controllable"]:
        result.forbidden = forbidden_uncontrollable(sup, step_event=step_event)
        events = sorted({u for _, u in result.forbidden})
        states = sorted({x for x, _ in result.forbidden})
        result.explanation = (
            f"H forbids uncontrollable event(s) {', '.join(events)} in {len(states)} state(s) "
            f"(e.g. {states[0]}), which uncontrollable terrain events reach"
            + (
                "; SupCon removes them and everything leading to them, so the supremal "
                "supervisor is empty"
                if empty
                else ""
            )
            + ". Make the event controllable (the gait may pause before stepping) or allow "
            "it at the old speed."
        )
    return result


def chart_generator(
    states: list[str], events: list[str], transitions: list[tuple[str, str, str]], initial: str
) -> Any:
    """A state chart driven by uncontrollable events (terrain classes, the operator's),
    every state marked."""
    return _generator("chart", states, dict.fromkeys(events, False), transitions, initial, states)
