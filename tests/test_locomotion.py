"""The hybrid robot's locomotion chart: transitions, hand-overs, false locomotion, step edges."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from terrainctl.core.chart_replay import resume_indices
from terrainctl.core.locomotion import (
    OPERATOR_RESUME,
    LocomotionChart,
    chart_events,
    chart_transitions,
    locomotion_summary,
    next_state,
    row_sum_step,
    run_chart,
)
from terrainctl.core.supervisor_des import chart_generator, properties
from terrainctl.errors import ConfigError
from terrainctl.stages.simulate_chart import parse_segments

from .learn_tables import invoke

CHART = LocomotionChart()


def test_wheel_leg_changes_pass_through_the_transitional_controllers() -> None:
    decisions = ["level_ground", "uneven", "uneven", "level_ground", "stair_up", "stair_up"]
    assert run_chart(CHART, decisions) == [
        "wheeled",
        "wheels_to_legs",
        "legged",
        "legs_to_wheels",
        "stair_ascent",
        "stair_ascent",
    ]
    # stairs are wheel-based: from legged they need legs_to_wheels first
    assert next_state(CHART, "legged", "stair_down") == "legs_to_wheels"
    assert next_state(CHART, "legs_to_wheels", "stair_down") == "stair_descent"
    # a transitional controller whose decision flips back turns round
    assert next_state(CHART, "wheels_to_legs", "level_ground") == "legs_to_wheels"
    # stopping needs no reconfiguration
    assert next_state(CHART, "legged", "nontraversable") == "stop"


def test_the_chart_is_a_deterministic_trim_automaton() -> None:
    transitions = chart_transitions(CHART)
    # 5 modes + 2 transitional states on 5 class events, and stop on the operator's event
    assert len(transitions) == 7 * 5 + 1
    assert transitions[-1] == ("stop", OPERATOR_RESUME, "wheeled")
    # in stop every terrain decision keeps stop: only the operator leaves it
    assert {x2 for x1, e, x2 in transitions if x1 == "stop" and e != OPERATOR_RESUME} == {"stop"}
    gen = chart_generator(CHART.states(), chart_events(CHART), transitions, "wheeled")
    assert not gen.Controllable(OPERATOR_RESUME) and not gen.Controllable("level_ground")
    assert properties(gen) == {
        "deterministic": True,
        "accessible": True,
        "coaccessible": True,
        "trim": True,
        "nonblocking": True,
    }


def test_false_locomotion_and_handovers_counted_by_hand() -> None:
    truth = ["level_ground"] * 3 + ["nontraversable"] * 3 + ["uneven"] * 3
    # decided: one frame late into stop; a false stop on level ground before that
    states = [
        "wheeled",
        "stop",
        "wheeled",
        "wheeled",
        "stop",
        "stop",
        "wheels_to_legs",
        "legged",
        "legged",
    ]
    s = locomotion_summary(CHART, truth, states, rate_hz=2.0)
    # wrong non-transitional frames: index 1 (stop on level ground), 3 (wheeled on nontraversable)
    assert s.false_locomotion_frames == 2 and s.false_locomotion_s == 1.0
    assert s.false_locomotion_episodes == 2
    assert s.manual_handovers == 2 and s.handovers_on_nontraversable == 1
    assert s.transitions == 1
    assert s.manual_frames == 3 and s.manual_s == 1.5


def test_stop_is_left_by_the_operator_not_by_the_next_decision() -> None:
    decisions = ["level_ground", "nontraversable", "level_ground", "level_ground", "uneven"]
    # without the operator's event the robot stays stopped whatever the recognizer says
    assert run_chart(CHART, decisions) == ["wheeled", "stop", "stop", "stop", "stop"]
    # the operator returns control before decision 3: back on wheels, then the decisions
    assert run_chart(CHART, decisions, resumes={3}) == [
        "wheeled",
        "stop",
        "stop",
        "wheeled",
        "wheels_to_legs",
    ]
    # the event outside stop does nothing; a resume into a Nontraversable decision stops again
    assert run_chart(CHART, decisions, resumes={0, 2}) == [
        "wheeled",
        "stop",
        "wheeled",
        "wheeled",
        "wheels_to_legs",
    ]
    assert run_chart(CHART, ["nontraversable"] * 3, resumes={1, 2}) == ["stop"] * 3


def test_operator_events_from_a_script_or_the_simulated_operator() -> None:
    frame = np.array([10, 11, 12, 14, 15])  # decisions' frame numbers (13 not kept)
    truth = ["nontraversable"] * 2 + ["level_ground"] * 3
    # scripted at 0.4 s and 0.45 s at 30 Hz: frames 12 and 13.5 → the decisions of 12 and 14
    assert resume_indices(frame, truth, 30.0, [0.4, 0.45]) == ({2, 3}, "scripted")
    assert resume_indices(frame, truth, 30.0, [9.0]) == (set(), "scripted")  # after the end
    # simulated: every decision off Nontraversable ground
    assert resume_indices(frame, truth, 30.0, None) == ({2, 3, 4}, "off nontraversable")


def test_unknown_class_is_refused() -> None:
    with pytest.raises(ConfigError, match="ice"):
        run_chart(CHART, ["level_ground", "ice"])


def test_row_sum_step_sees_a_depth_edge_and_not_a_smooth_floor() -> None:
    rows = np.linspace(1.5, 0.5, 48, dtype=np.float32)[:, None]  # the floor nears row by row
    floor = np.repeat(rows, 64, axis=1)
    # largest relative jump between neighbouring rows: about 0.021/0.52 = 4 % < 8 %
    assert not row_sum_step(floor, CHART)
    stair = floor.copy()
    stair[36:] += 0.3  # a step down 3/4 down the image: 0.3 m deeper below row 36
    assert row_sum_step(stair, CHART)
    blind = np.full((48, 64), np.nan, dtype=np.float32)
    assert not row_sum_step(blind, CHART)


def test_segments_parse() -> None:
    assert parse_segments("stair_down:0-10,level_ground:10-20", "x") == [
        ("stair_down", 0, 10),
        ("level_ground", 10, 20),
    ]
    with pytest.raises(Exception, match="class:first-end"):
        parse_segments("stair_down:0", "x")


def test_hybrid5_route_replay_end_to_end(tmp_path: Path) -> None:
    """synth-dataset → ingest → features → train → chart → simulate on the recorded route.

    The numbers are golden for seed 0 at small scale (the world and the fit are
    deterministic); the hand-over count also follows from the route itself: three
    Nontraversable segments, each entered once when the filter is right.
    """
    logs, cap, feat = tmp_path / "logs", tmp_path / "cap", tmp_path / "feat"
    for args in (
        ("synth-dataset", "-o", logs, "--preset", "hybrid5"),
        ("ingest", logs, "-o", cap),
        ("features", cap, "-o", feat, "--extractor", "depth-quadtree"),
        (
            "train",
            feat / "depth-quadtree.parquet",
            "-o",
            tmp_path / "m.skops",
            "--model",
            "svm-linear",
            "--cv",
            "split",
        ),
        ("synth-controller", "--chart", "hybrid5", "-o", tmp_path / "chart"),
    ):
        code, _, message = invoke(*args)
        assert code == 0, message
    code, stdout, message = invoke(
        "simulate",
        "--controller",
        tmp_path / "chart",
        "--model",
        tmp_path / "m.skops",
        "--features",
        feat / "depth-quadtree.parquet",
        "--captures",
        cap,
        "--window",
        "3",
        "--json",
    )
    assert code == 0, message
    (route,) = json.loads(stdout)["routes"]
    assert route["frames"] == 90
    assert route["manual_handovers"] == route["handovers_on_nontraversable"] == 3
    assert route["raw_accuracy"] == pytest.approx(80 / 90)
    assert route["filtered_accuracy"] == pytest.approx(72 / 90)
    assert route["false_locomotion_frames"] == 18
    assert (route["step_edges_seen"], route["stair_mode_frames"]) == (9, 10)
    # the simulated operator hands back in the first frame off Nontraversable ground; the
    # vote (window 3) still says Nontraversable there once per segment, so the robot stops
    # again and the operator hands back again: 2 events per hand-over, no new hand-over
    assert route["operator"] == "off nontraversable" and route["operator_resumes"] == 6
    # an operator who never returns control: the first hand-over is the last
    script = tmp_path / "operator.toml"
    script.write_text("operator = []\n")
    code, stdout, message = invoke(
        "simulate", "--controller", tmp_path / "chart", "--model", tmp_path / "m.skops",
        "--features", feat / "depth-quadtree.parquet", "--captures", cap, "--window", "3",
        "--route", script, "--json",
    )  # fmt: skip
    assert code == 0, message
    (stuck,) = json.loads(stdout)["routes"]
    assert stuck["operator"] == "scripted" and stuck["operator_resumes"] == 0
    assert stuck["manual_handovers"] == 1
    assert (route["manual_frames"], stuck["manual_frames"]) == (30, 69)
    code, stdout, message = invoke(
        "simulate", "--controller", tmp_path / "chart", "--model", tmp_path / "m.skops",
        "--features", feat / "depth-quadtree.parquet", "--captures", cap, "--window", "3",
        "--route", script,
    )  # fmt: skip
    assert code == 0, message
    text = " ".join(stdout.split())
    assert "operator: scripted" in text
    script.write_text('[[segment]]\nterrain = "uneven"\nsamples = 3\n')
    code, _, message = invoke(
        "simulate", "--controller", tmp_path / "chart", "--model", tmp_path / "m.skops",
        "--features", feat / "depth-quadtree.parquet", "--captures", cap, "--route", script,
    )  # fmt: skip
    assert code == 2 and "give only [[operator]] events" in message
    code, _, message = invoke(
        "simulate", "--controller", tmp_path / "chart", "--model", tmp_path / "m.skops"
    )
    assert code == 2 and "--captures" in message


def test_route_report_json_holds_the_locomotion_summary_inline() -> None:
    from terrainctl.core.chart_replay import ChartReplay, RouteReport

    truth = ["level_ground", "nontraversable", "nontraversable"]
    loco = locomotion_summary(CHART, truth, ["wheeled", "wheeled", "stop"], rate_hz=2.0)
    report = RouteReport("r.mcap", 3, 1.0, 2 / 3, 1.0, 1, loco, "scripted", 0, 0, 0)
    doc = ChartReplay("vote", 3, 2.0, [report]).to_json()
    assert set(doc) == {"filter", "window", "rate_hz", "routes"}
    (route,) = doc["routes"]
    assert route["manual_handovers"] == 1 and route["handovers_on_nontraversable"] == 1
    assert route["false_locomotion_frames"] == 1 and route["manual_s"] == 0.5
    assert "locomotion" not in route and route["recording"] == "r.mcap"
