"""neffer.evaluation.statistics: each statistic against a hand-computed value or a property a
reader of the tables relies on (intervals contain their point, seeded bootstraps repeat bit
for bit, Holm skips the tests that were not run), and the argument checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neffer.evaluation import statistics as st

stats = pytest.importorskip("scipy.stats")
pytest.importorskip("statsmodels")
pytest.importorskip("rliable")

A = np.array([5.0, 7.0, 6.0, 8.0])
B = np.array([4.0, 5.0, 5.0, 6.0])
"""Differences 1, 2, 1, 2: mean 1.5, sd sqrt(1/3), t = 1.5 / (sd / 2) = sqrt(27), df 3."""

T_975_DF3 = 3.182446305284263
"""The 97.5% quantile of Student's t with 3 degrees of freedom (tables)."""


def rng_scores(seed: int, shape: tuple[int, ...], shift: float = 0.0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=shape) + shift


# ----------------------------------------------------------------------------- t tests

def test_paired_t_matches_the_hand_computed_interval_and_p():
    r = st.paired_t(A, B)
    half = T_975_DF3 * math.sqrt(1 / 3) / 2
    assert r["n"] == 4 and r["diff"] == pytest.approx(1.5)
    assert r["sd"] == pytest.approx(math.sqrt(1 / 3))
    assert (r["lo"], r["hi"]) == pytest.approx((1.5 - half, 1.5 + half), rel=1e-9)
    # df = 3: P(|T| > t) = 1 - (2/pi) (t / (sqrt3 (1 + t^2/3)) + atan(t / sqrt3)), t/sqrt3 = 3
    assert r["p"] == pytest.approx(1 - 2 / math.pi * (0.3 + math.atan(3)), rel=1e-9)
    assert r["wilcoxon_p"] == pytest.approx(0.125)  # all 4 differences positive: 2 / 2^4


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("alpha", [0.01, 0.05, 0.2])
def test_paired_t_interval_contains_the_mean_difference_and_narrows_with_alpha(seed, alpha):
    a, b = rng_scores(seed, (7,)), rng_scores(seed + 100, (7,))
    r, wide = st.paired_t(a, b, alpha), st.paired_t(a, b, alpha / 2)
    assert r["lo"] < r["diff"] < r["hi"]
    assert r["diff"] == pytest.approx(np.mean(a - b))
    assert wide["lo"] < r["lo"] and r["hi"] < wide["hi"]
    assert (r["p"] < alpha) == (not r["lo"] < 0 < r["hi"])  # the test and its interval agree


def test_paired_t_without_differences_has_no_p_values():
    r = st.paired_t(A, A)
    assert r["diff"] == 0 and r["lo"] == r["hi"] == 0
    assert math.isnan(r["p"]) and math.isnan(r["wilcoxon_p"])


def test_one_sample_t_is_paired_t_against_zero():
    one, paired = st.one_sample_t(A - B), st.paired_t(A, B)
    assert one["mean"] == pytest.approx(paired["diff"])
    for key in ("lo", "hi", "p", "n", "sd"):
        assert one[key] == pytest.approx(paired[key])
    assert math.isnan(st.one_sample_t([0.0, 0.0, 0.0])["p"])


T_95_DF3 = 2.353363434801823
"""The 95% quantile of Student's t with 3 degrees of freedom (tables)."""


@pytest.mark.parametrize("alternative, value", [("less", 2.5), ("greater", 0.5)])
def test_one_sided_t_bound_and_p_by_hand(alternative, value):
    d = A - B  # mean 1.5, sd sqrt(1/3)
    r = st.one_sided_t(d, value, alternative)
    half = T_95_DF3 * math.sqrt(1 / 3) / 2
    assert r["bound"] == pytest.approx(1.5 + half if alternative == "less" else 1.5 - half)
    t = (1.5 - value) / (math.sqrt(1 / 3) / 2)
    want = stats.t.cdf(t, 3) if alternative == "less" else stats.t.sf(t, 3)
    assert r["p"] == pytest.approx(want) and r["p"] < 0.05  # 1.5 is 1 below 2.5, above 0.5
    # the test rejects exactly where the bound is on the alternative's side of the value
    assert (r["bound"] < value) if alternative == "less" else (r["bound"] > value)


# ----------------------------------------------------------------------------- Holm

def test_holm_matches_a_hand_computed_example():
    # sorted 0.001, 0.02, 0.04, 0.5 times 4, 3, 2, 1 = 0.004, 0.06, 0.08, 0.5 (running max)
    out = st.holm([0.001, 0.02, 0.5, 0.04])
    assert [a.p for a in out] == pytest.approx([0.004, 0.06, 0.5, 0.08])
    assert [a.reject for a in out] == [True, False, False, False]
    assert [a.reject for a in st.holm([0.001, 0.02, 0.5, 0.04], alpha=0.1)] == \
        [True, True, False, True]


def test_holm_passes_nan_through_and_leaves_it_out_of_the_family():
    out = st.holm({"a": 0.01, "b": float("nan"), "c": 0.04, "d": 0.03})
    assert list(out) == ["a", "b", "c", "d"]
    # a family of 3, not 4: 0.01 * 3, max(0.03 * 2, 0.04 * 1) twice
    assert out["a"] == (pytest.approx(0.03), True)
    assert math.isnan(out["b"].p) and out["b"].reject is False
    assert out["c"].p == pytest.approx(0.06) and out["d"].p == pytest.approx(0.06)
    assert all(math.isnan(a.p) for a in st.holm([float("nan")] * 2))
    assert st.holm({}) == {}


# ----------------------------------------------------------------------------- TOST

@pytest.mark.parametrize("margin, shift, equivalent", [
    (1.0, 0.0, True),     # near-identical, a generous margin
    (0.001, 0.0, False),  # near-identical, a margin below the noise
    (1.0, 3.0, False),    # shifted by 3 margins
])
def test_tost_paired(margin, shift, equivalent):
    a = rng_scores(0, (10,))
    b = a + rng_scores(1, (10,)) * 0.01 + shift
    r = st.tost_paired(a, b, margin)
    assert r["equivalent"] is equivalent and r["margin"] == margin
    assert (r["p"] < 0.05) is equivalent
    # the 90% interval of the difference lies inside the margins exactly when equivalent
    assert (-margin < r["lo"] and r["hi"] < margin) is equivalent
    t = st.paired_t(a, b, alpha=0.10)
    assert (r["lo"], r["hi"]) == pytest.approx((t["lo"], t["hi"]))


@pytest.mark.parametrize("margin", [0.0, -1.0, float("nan"), float("inf")])
def test_tost_refuses_a_margin_that_is_not_positive(margin):
    with pytest.raises(ValueError, match="tost_paired.margin"):
        st.tost_paired(A, B, margin)


# ----------------------------------------------------------------------------- Wilson

def test_wilson_at_the_ends():
    lo, hi = st.wilson(0, 10)
    assert lo == 0.0 and round(hi, 3) == 0.278  # z^2 / (n + z^2) at z = 1.96
    lo, hi = st.wilson(10, 10)
    assert hi == pytest.approx(1.0) and round(lo, 3) == 0.722


@pytest.mark.parametrize("k, n", [(1, 10), (5, 10), (37, 100), (3, 3)])
def test_wilson_contains_the_proportion_and_stays_in_the_unit_interval(k, n):
    lo, hi = st.wilson(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0 + 1e-12
    wide = st.wilson(k, n, alpha=0.01)
    assert wide[0] <= lo and hi <= wide[1]


# ----------------------------------------------------------------------------- IQM, P(X > Y)

@pytest.mark.parametrize("shape", [(8,), (4, 3), (12, 5)])
def test_iqm_is_the_quarter_trimmed_mean(shape):
    x = rng_scores(2, shape)
    assert st.iqm(x) == pytest.approx(stats.trim_mean(x.ravel(), 0.25), rel=1e-12)
    assert st.iqm(np.arange(8.0)) == pytest.approx(3.5)  # the mean of 2, 3, 4, 5


def test_iqm_interval_contains_the_point_and_repeats_bit_for_bit():
    x = rng_scores(3, (10, 4))
    np.random.seed(123)  # noqa: NPY002  (the caller's global RNG must be left as it was)
    before = np.random.get_state()  # noqa: NPY002
    first = st.iqm_interval(x, reps=300, seed=7)
    after = np.random.get_state()  # noqa: NPY002
    assert np.array_equal(before[1], after[1]) and before[2:] == after[2:]
    point, lo, hi = first
    assert point == pytest.approx(st.iqm(x)) and lo < point < hi
    assert st.iqm_interval(x, reps=300, seed=7) == first  # exact, not approx
    assert st.iqm_interval(x, reps=300, seed=8) != first


def test_probability_of_improvement():
    # rliable runs one Mann-Whitney U per task and replicate (~1 ms each): few of both here
    x = rng_scores(4, (6, 2))
    p, lo, hi = st.probability_of_improvement(x + 100, x, reps=20)
    assert p == pytest.approx(1.0) and lo == pytest.approx(1.0) and hi == pytest.approx(1.0)
    p, lo, hi = st.probability_of_improvement(x, x + 100, reps=20)
    assert p == pytest.approx(0.0) and hi == pytest.approx(0.0)
    p, lo, hi = st.probability_of_improvement(x, x.copy(), reps=100)
    assert p == 0.5 and lo < 0.5 < hi
    y = x[:4] + 0.3  # fewer runs than x: allowed, the tasks match
    assert st.probability_of_improvement(x, y, reps=50, seed=1) == \
        st.probability_of_improvement(x, y, reps=50, seed=1)


# ----------------------------------------------------------------------------- bad inputs

@pytest.mark.parametrize("call, name", [
    (lambda: st.paired_t([1.0], [2.0]), "paired_t.a"),
    (lambda: st.paired_t([1.0, 2.0, 3.0], [1.0, 2.0]), "paired_t.b"),
    (lambda: st.paired_t([1.0, np.nan], [1.0, 2.0]), "paired_t.a"),
    (lambda: st.paired_t([[1.0, 2.0]], [[1.0, 2.0]]), "paired_t.a"),
    (lambda: st.paired_t(A, B, alpha=1.5), "paired_t.alpha"),
    (lambda: st.one_sample_t([1.0]), "one_sample_t.x"),
    (lambda: st.one_sample_t(["a", "b"]), "one_sample_t.x"),
    (lambda: st.one_sided_t(A, 0.5, "below"), "one_sided_t.alternative"),
    (lambda: st.one_sided_t([1.0], 0.5, "less"), "one_sided_t.x"),
    (lambda: st.holm([0.1, 1.2]), r"holm.pvalues\[1\]"),
    (lambda: st.holm({"x": -0.1}), r"holm.pvalues\['x'\]"),
    (lambda: st.holm("0.1"), "holm.pvalues"),
    (lambda: st.tost_paired(A, B, 1.0, alpha=0.6), "tost_paired.alpha"),
    (lambda: st.tost_paired(A, B[:3], 1.0), "tost_paired.b"),
    (lambda: st.wilson(-1, 10), r"wilson.k must be an int in \[0, 10\]"),
    (lambda: st.wilson(11, 10), r"wilson.k must be an int in \[0, 10\]"),
    (lambda: st.wilson(0, 0), r"wilson.n must be an int in \[1, inf\)"),
    (lambda: st.wilson(1.5, 10), "wilson.k"),
    (lambda: st.iqm(np.zeros((2, 2, 2))), r"iqm.scores .* got shape \(2, 2, 2\)"),
    (lambda: st.iqm([]), "iqm.scores"),
    (lambda: st.iqm([1.0, np.inf]), "iqm.scores"),
    (lambda: st.iqm_interval(np.ones((3, 2)), reps=0), "iqm_interval.reps"),
    (lambda: st.iqm_interval(np.ones((3, 2)), seed=-1), "iqm_interval.seed"),
    (lambda: st.probability_of_improvement(np.ones((3, 2)), np.ones((3, 3))),
     "probability_of_improvement.y"),
    (lambda: st.probability_of_improvement(np.ones((3, 2, 1)), np.ones((3, 2))),
     "probability_of_improvement.x"),
])
def test_bad_inputs_raise_value_errors_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_a_one_dimensional_score_array_is_one_task():
    x = rng_scores(5, (9,))
    assert st.iqm(x) == st.iqm(x[:, None])
    assert st.iqm_interval(x, reps=100) == st.iqm_interval(x[:, None], reps=100)
    assert st.probability_of_improvement(x, x - 1, reps=50) == \
        st.probability_of_improvement(x[:, None], x[:, None] - 1, reps=50)


def test_rliables_logging_never_holds_a_redirected_stderr():
    # absl.logging (imported by rliable) would close the stderr it was imported under when an
    # app (Hydra) configures logging anew: it must hold the process's own stderr
    import sys

    st.iqm_interval(np.ones((3, 2)), reps=10)
    stream = sys.modules["absl.logging"].get_absl_handler().python_handler.stream
    assert stream is sys.__stderr__
