"""The pure filters of terrainctl.core.simulation on hand-made streams: delays, glitches and HMM
posteriors known in advance (no CLI, no files)."""

from __future__ import annotations

import numpy as np
import pytest
from hmmlearn.hmm import CategoricalHMM

from terrainctl.core.simulation import (
    confusion_pools,
    consecutive_filter,
    detection_delays,
    draw_stream,
    emission_from_confusion,
    forward_posteriors,
    hmm_filter,
    recorded_stream,
    route_truth,
    sticky_hmm,
    switches,
    vote_filter,
)
from terrainctl.errors import ConfigError

CLEAN = np.array([0] * 20 + [1] * 20, dtype=np.intp)


def _first(values: np.ndarray, value: int) -> int:
    return int(np.flatnonzero(values == value)[0])


# --- route_truth ------------------------------------------------------------------------


def test_route_truth_repeats_each_class() -> None:
    truth = route_truth([(1, 2), (0, 3), (2, 1)])
    assert truth.tolist() == [1, 1, 0, 0, 0, 2]
    assert truth.dtype == np.intp


# --- vote_filter ------------------------------------------------------------------------


@pytest.mark.parametrize("window", [1, 3, 5, 13])
def test_vote_detects_a_clean_switch_half_a_window_late(window: int) -> None:
    # seed 002 Table 4: delay (N-1)/2 frames, 0 at N = 1 and 6 (the paper's 180 ms) at 13
    out = vote_filter(CLEAN, window)
    need = (window + 1) // 2
    # the 1s in the window at t >= 20 are t - 19; they reach (N+1)/2 at t = 19 + (N+1)/2
    assert _first(out, 1) == 20 + need - 1
    assert out[:20].tolist() == [0] * 20
    assert out[20 + need - 1 :].tolist() == [1] * (20 - need + 1)
    (change,) = detection_delays(CLEAN, out)
    assert (change.at, change.true, change.delay) == (20, 1, (window - 1) // 2)
    assert change.delay == {1: 0, 3: 1, 5: 2, 13: 6}[window]
    assert change.delay * 30 == {1: 0, 3: 30, 5: 60, 13: 180}[window]  # Table 4's ms row


def test_vote_window_one_is_the_raw_stream() -> None:
    raw = np.array([0, 1, 2, 1, 0, 0, 2], dtype=np.intp)
    assert vote_filter(raw, 1).tolist() == raw.tolist()


def test_vote_removes_an_isolated_glitch() -> None:
    raw = np.array([0] * 10 + [1] + [0] * 10, dtype=np.intp)
    assert vote_filter(raw, 3).tolist() == [0] * 21


def test_vote_without_a_majority_keeps_the_previous_decision() -> None:
    # window 3 over 0 0 0 1 2 ...: at t=4 the window is 0, 1, 2 (no class has 2 votes)
    raw = np.array([0, 0, 0, 1, 2, 2], dtype=np.intp)
    assert vote_filter(raw, 3).tolist() == [0, 0, 0, 0, 0, 2]


@pytest.mark.parametrize("window", [2, 4, 14])
def test_vote_even_window_is_refused(window: int) -> None:
    with pytest.raises(ConfigError, match="odd"):
        vote_filter(CLEAN, window)


@pytest.mark.parametrize("window", [0, -3])
def test_vote_window_below_one_is_refused(window: int) -> None:
    with pytest.raises(ConfigError, match="at least 1"):
        vote_filter(CLEAN, window)


# --- consecutive_filter -----------------------------------------------------------------


def test_consecutive_switches_after_k_in_a_row() -> None:
    out = consecutive_filter(CLEAN, 4)
    # run of 1s is 1 at t=20 ... 4 at t=23
    assert _first(out, 1) == 23
    assert out[:23].tolist() == [0] * 23
    assert [c.delay for c in detection_delays(CLEAN, out)] == [3]


def test_consecutive_ignores_a_shorter_run_of_glitches() -> None:
    raw = np.array([0] * 10 + [1] * 3 + [0] * 10, dtype=np.intp)
    assert consecutive_filter(raw, 4).tolist() == [0] * 23
    # one more glitch and the run is long enough: switches at its 4th frame (t=13)
    raw = np.array([0] * 10 + [1] * 4 + [0] * 10, dtype=np.intp)
    out = consecutive_filter(raw, 4)
    assert out.tolist() == [0] * 13 + [1] + [1] * 3 + [0] * 7


def test_consecutive_window_zero_is_refused() -> None:
    with pytest.raises(ConfigError, match="at least 1"):
        consecutive_filter(CLEAN, 0)


# --- forward_posteriors / hmm_filter ----------------------------------------------------


def _hmm(start: list[float], trans: list[list[float]], emit: list[list[float]]) -> CategoricalHMM:
    model = CategoricalHMM(n_components=len(start), n_features=len(emit[0]), init_params="")
    model.startprob_ = np.array(start)
    model.transmat_ = np.array(trans)
    model.emissionprob_ = np.array(emit)
    return model


HAND = _hmm([0.6, 0.4], [[0.9, 0.1], [0.2, 0.8]], [[0.7, 0.3], [0.4, 0.6]])


def test_forward_posteriors_by_hand() -> None:
    # observations 0, 1
    # t=0: start * emit[:, 0] = [0.6 * 0.7, 0.4 * 0.4] = [0.42, 0.16] → / 0.58
    #      = [21/29, 8/29]
    # t=1: predict = [21/29 * 0.9 + 8/29 * 0.2, 21/29 * 0.1 + 8/29 * 0.8]
    #              = [20.5/29, 8.5/29]
    #      * emit[:, 1] = [20.5 * 0.3, 8.5 * 0.6] / 29 = [6.15, 5.1] / 29 → / (11.25 / 29)
    #      = [6.15 / 11.25, 5.1 / 11.25] = [41/75, 34/75]
    alpha = forward_posteriors(HAND, np.array([0, 1], dtype=np.intp))
    assert alpha == pytest.approx(np.array([[21 / 29, 8 / 29], [41 / 75, 34 / 75]]), abs=1e-12)


def test_forward_posteriors_match_hmmlearn_at_the_last_step() -> None:
    rng = np.random.default_rng(7)
    model = _hmm(
        [0.5, 0.3, 0.2],
        [[0.8, 0.15, 0.05], [0.1, 0.7, 0.2], [0.25, 0.25, 0.5]],
        [[0.6, 0.3, 0.1], [0.2, 0.5, 0.3], [0.1, 0.2, 0.7]],
    )
    obs = rng.integers(0, 3, size=60).astype(np.intp)
    alpha = forward_posteriors(model, obs)
    assert alpha.shape == (60, 3)
    assert alpha.sum(axis=1) == pytest.approx(np.ones(60), abs=1e-12)
    # smoothing and filtering agree at the last step of a sequence
    smoothed = model.predict_proba(obs.reshape(-1, 1))
    assert alpha[-1] == pytest.approx(smoothed[-1], abs=1e-10)
    # ... so every filtered row is hmmlearn's last smoothed row of the prefix
    for t in (0, 1, 17, 42):
        prefix = model.predict_proba(obs[: t + 1].reshape(-1, 1))
        assert alpha[t] == pytest.approx(prefix[-1], abs=1e-10)
    # no look-ahead: the first rows do not depend on what follows
    other = obs.copy()
    other[30:] = (other[30:] + 1) % 3
    assert forward_posteriors(model, other)[:30] == pytest.approx(alpha[:30], abs=0)


def test_forward_posteriors_do_not_underflow() -> None:
    # 2000 steps of one symbol: unnormalised alphas would reach 0.1**2000
    model = _hmm([0.5, 0.5], [[0.99, 0.01], [0.01, 0.99]], [[0.9, 0.1], [0.1, 0.9]])
    alpha = forward_posteriors(model, np.ones(2000, dtype=np.intp))
    assert np.isfinite(alpha).all()
    # the fixed point of one-symbol filtering: P(state 1) ≈ 0.9987
    assert alpha[-1, 1] > 0.998


def test_sticky_hmm_parameters() -> None:
    emission = emission_from_confusion(np.array([[8, 1, 1], [0, 9, 1], [2, 0, 8]]))
    model = sticky_hmm(3, 0.9, emission)
    assert model.startprob_ == pytest.approx([1 / 3] * 3)
    assert model.transmat_ == pytest.approx(
        np.array([[0.9, 0.05, 0.05], [0.05, 0.9, 0.05], [0.05, 0.05, 0.9]])
    )
    assert model.transmat_.sum(axis=1) == pytest.approx([1, 1, 1])
    assert model.emissionprob_ is emission


@pytest.mark.parametrize("stay", [0.0, 1.0, 1.5])
def test_sticky_hmm_refuses_stay_outside_0_1(stay: float) -> None:
    # the core names the value in its own words; the CLI spells the parameter as its flag
    with pytest.raises(ConfigError, match=f"^stickiness {stay}: must be between") as caught:
        sticky_hmm(2, stay, np.full((2, 2), 0.5))
    assert caught.value.param == "stickiness"
    assert str(caught.value.spelt("--stickiness")).startswith(f"--stickiness {stay}: must")


def test_emission_from_confusion_laplace_rows() -> None:
    # [[3, 1], [0, 2]] + 1 → [[4, 2], [1, 3]] → rows / 6 and / 4
    rows = emission_from_confusion(np.array([[3, 1], [0, 2]]))
    assert rows == pytest.approx(np.array([[4 / 6, 2 / 6], [1 / 4, 3 / 4]]))


def test_hmm_filter_removes_isolated_glitches() -> None:
    emission = np.array([[0.9, 0.1], [0.1, 0.9]])
    model = sticky_hmm(2, 0.99, emission)
    raw = CLEAN.copy()
    glitches = [5, 12, 27, 34]
    raw[glitches] = 1 - raw[glitches]
    out = hmm_filter(raw, model)
    assert out.dtype == np.intp
    assert out[glitches].tolist() == CLEAN[glitches].tolist()
    assert switches(out) == 1
    assert out[:20].tolist() == [0] * 20
    (change,) = detection_delays(CLEAN, out)
    # P(state 1) before the switch sits at the fixed point ~0.0013 (the glitch at 12 is
    # forgotten by then); each 1 multiplies the odds by 9 after the 0.99 / 0.01 transition:
    # t=20: (0.0013 * 0.99 + 0.9987 * 0.01) = 0.0113 → odds 0.0114 * 9 → P 0.093
    # t=21: (0.093 * 0.99 + 0.907 * 0.01) = 0.101 → odds 0.1125 * 9 → P 0.503 > 1/2
    assert change.delay == 1
    assert out[21:].tolist() == [1] * 19


# --- draw_stream / confusion_pools ------------------------------------------------------


POOLS = {0: np.array([0, 0, 0, 1], dtype=np.intp), 1: np.array([1, 1, 2], dtype=np.intp)}


def test_draw_stream_is_seeded() -> None:
    truth = route_truth([(0, 40), (1, 40), (0, 40)])
    a = draw_stream(truth, POOLS, seed=3)
    b = draw_stream(truth, POOLS, seed=3)
    c = draw_stream(truth, POOLS, seed=4)
    assert a.tolist() == b.tolist()
    assert a.tolist() != c.tolist()
    assert a.shape == truth.shape


def test_draw_stream_draws_from_the_true_class_pool() -> None:
    truth = route_truth([(0, 50), (1, 50), (0, 50)])
    for seed in range(5):
        raw = draw_stream(truth, POOLS, seed=seed)
        assert set(raw[truth == 0].tolist()) <= {0, 1}
        assert set(raw[truth == 1].tolist()) <= {1, 2}
    # a pool of one value gives exactly that value
    raw = draw_stream(truth, {0: np.array([1]), 1: np.array([0])}, seed=0)
    assert raw.tolist() == (1 - truth).tolist()


def test_confusion_pools() -> None:
    pools = confusion_pools(np.array([[3, 1], [0, 2]]))
    assert set(pools) == {0, 1}
    assert pools[0].tolist() == [0, 0, 0, 1]
    assert pools[1].tolist() == [1, 1]


def test_confusion_pools_leave_out_empty_rows() -> None:
    pools = confusion_pools(np.array([[2, 0, 1], [0, 0, 0], [0, 1, 1]]))
    assert set(pools) == {0, 2}
    assert pools[0].tolist() == [0, 0, 2]
    assert pools[2].tolist() == [1, 2]


# --- detection_delays / switches --------------------------------------------------------


def test_detection_delays_with_a_missed_change() -> None:
    truth = np.array([0] * 5 + [1] * 5 + [0] * 5, dtype=np.intp)
    # change to 1 at t=5 caught at t=7 (delay 2 frames); change back to 0 at t=10 never
    decided = np.array([0] * 7 + [1] * 8, dtype=np.intp)
    changes = detection_delays(truth, decided)
    assert [(c.at, c.true, c.delay) for c in changes] == [(5, 1, 2), (10, 0, None)]


def test_detection_delays_of_a_route_without_a_change() -> None:
    # one segment: no change to detect (a one-segment route must replay)
    assert detection_delays(np.zeros(6, dtype=np.intp), np.ones(6, dtype=np.intp)) == []


def test_detection_delays_immediate() -> None:
    truth = np.array([0, 0, 1, 1, 2], dtype=np.intp)
    assert [c.delay for c in detection_delays(truth, truth)] == [0, 0]


def test_switches() -> None:
    assert switches(np.array([0, 0, 1, 1, 0])) == 2
    assert switches(np.array([], dtype=np.intp)) == 0
    assert switches(np.array([3])) == 0
    assert switches(np.array(["V08", "V08", "V06"], dtype=object)) == 1


# --- recorded_stream --------------------------------------------------------------------


def test_recorded_stream_reads_consecutive_predictions_of_a_run() -> None:
    tape = [0, 0, 1, 1]
    windows = {tuple(tape[(s + i) % 4] for i in range(3)) for s in range(4)}
    truth = route_truth([(0, 3), (1, 2), (0, 3)])
    runs = {0: [np.array(tape, dtype=np.intp)], 1: [np.array([1, 2], dtype=np.intp)]}
    for seed in range(6):
        raw = recorded_stream(truth, runs, seed)
        assert tuple(raw[:3]) in windows and tuple(raw[5:]) in windows
        assert tuple(raw[3:5]) in {(1, 2), (2, 1)}
    assert recorded_stream(truth, runs, 3).tolist() == recorded_stream(truth, runs, 3).tolist()


def test_recorded_stream_keeps_the_clustering_of_errors() -> None:
    # one test run whose 20 errors come in one block: replayed in order they stay one block
    # (at most 2 switches over 40 frames); drawn i.i.d. from the same 40 they scatter
    run = np.array([0] * 20 + [1] * 20, dtype=np.intp)
    truth = route_truth([(0, 40)])
    recorded = recorded_stream(truth, {0: [run]}, seed=0)
    drawn = draw_stream(truth, {0: run}, seed=0)
    assert np.mean(recorded == 0) == 0.5 and switches(recorded) <= 2
    assert switches(drawn) > 10
    # a vote of 3 removes scattered errors but not a block of them
    assert np.mean(vote_filter(recorded, 3) == 0) == 0.5
