"""The project's statistics, computed as the reinforcement-learning field reports them, by the
reference libraries (this module is the one place they are computed):

- over seeds: the paired t interval and test of a difference a - b, with the Wilcoxon
  signed-rank test beside it (:func:`paired_t`, :func:`one_sample_t`; ``scipy.stats``), the
  Holm (1979) correction of a family of p-values (:func:`holm`; ``statsmodels``) and the
  equivalence of two arms within a margin by two one-sided tests (Schuirmann 1987,
  :func:`tost_paired`; ``statsmodels``);
- over episodes: the Wilson (1927) score interval of a success count (:func:`wilson`;
  ``statsmodels``);
- over (runs, tasks) score arrays: the interquartile mean and the probability of improvement
  with their stratified-bootstrap intervals (Agarwal et al. 2021, "Deep reinforcement
  learning at the edge of the statistical precipice"; :func:`iqm`, :func:`iqm_interval`,
  :func:`probability_of_improvement`; ``rliable``).

scipy is a core dependency; statsmodels and rliable come with the ``study`` extra (``pip
install 'neffer[study]'``); each is imported when a function needs it. Every function checks
its arguments once, on entry, and raises ``ValueError`` naming ``function.argument`` and what
is allowed.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from neffer._checks import check_float, check_int

__all__ = [
    "Adjusted",
    "holm",
    "iqm",
    "iqm_interval",
    "BOOTSTRAP_REPS",
    "one_sample_t",
    "one_sided_t",
    "paired_t",
    "probability_of_improvement",
    "tost_paired",
    "wilson",
]

_SEED_MAX = 2**32 - 1
"""The largest seed numpy's legacy global RNG (the one rliable draws from) accepts."""


class Adjusted(NamedTuple):
    """One Holm-adjusted p-value and whether its hypothesis is rejected at the family's
    ``alpha`` (``nan`` and ``False`` for a p-value that was ``nan``)."""

    p: float
    reject: bool


# ----------------------------------------------------------------------------- checks

def _lib(owner: str, module: str) -> ModuleType:
    """``module`` imported, or an ``ImportError`` saying how to install it."""
    try:
        lib = importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"{owner} needs {module.split('.')[0]}, which the 'study' extra "
                          f"installs: pip install 'neffer[study]'") from e
    if module.startswith("rliable"):
        _unbind_absl_stderr()
    return lib


def _unbind_absl_stderr() -> None:
    """rliable imports absl.logging, whose handler keeps the ``sys.stderr`` of the moment it
    was imported and closes that stream when logging is configured anew (Hydra does at every
    app start) unless it is the process's own: where stderr was redirected (a test's capture,
    a notebook), that closes the redirection's file. Point it at ``sys.__stderr__``, which it
    never closes."""
    import sys

    absl_logging = sys.modules.get("absl.logging")
    if absl_logging is not None and sys.__stderr__ is not None:
        absl_logging.get_absl_handler().python_handler.stream = sys.__stderr__


def _got(arr: np.ndarray | None, x: Any) -> str:
    """What an array argument was, for an error message."""
    if arr is None:
        return f"{x!r:.80}"
    return f"shape {arr.shape}" + ("" if np.all(np.isfinite(arr)) else " with non-finite values")


def _sample(owner: str, name: str, x: Any, min_n: int = 2) -> np.ndarray:
    """``x`` as a 1-D float64 array of at least ``min_n`` finite values."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 1 or arr.size < min_n or not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} must be a 1-D array of at least {min_n} finite "
                         f"values (one per seed), got {_got(arr, x)}")
    return arr


def _pair(owner: str, a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    """``a`` and ``b`` as paired samples: 1-D, finite, the same length n >= 2."""
    a, b = _sample(owner, "a", a), _sample(owner, "b", b)
    if b.size != a.size:
        raise ValueError(f"{owner}.b must have the length of a ({a.size}, one value per "
                         f"seed, paired), got {b.size}")
    return a, b


def _scores(owner: str, name: str, x: Any) -> np.ndarray:
    """``x`` as a (runs, tasks) float64 array of finite values (a 1-D array is one task)."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.ndim == 1:
        arr = arr[:, None]
    if arr is None or arr.ndim != 2 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name} must be a non-empty (runs, tasks) array of finite "
                         f"scores (1-D: one task), got {_got(arr, x)}")
    return arr


def _alpha(owner: str, alpha: Any, hi: float = 1.0) -> float:
    return check_float(owner, "alpha", alpha, 0.0, hi, lo_open=True, hi_open=True)


@contextlib.contextmanager
def _global_rng_seeded(seed: int) -> Iterator[None]:
    """numpy's legacy global RNG seeded with ``seed`` inside the block, its previous state
    restored after it. rliable's bootstraps draw their indices from ``np.random.choice``
    (its ``random_state`` argument reaches arch's bootstrap but not the indices rliable
    draws itself), so this is what makes them repeatable. Not thread-safe: the global RNG is
    shared by the process."""
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002  (rliable reads the legacy global RNG)
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


# ----------------------------------------------------------------------------- over seeds

def _t_summary(stats: ModuleType, d: np.ndarray, confidence: float) -> tuple[float, ...]:
    """Mean, sd, and the two-sided ``confidence`` t interval of the mean of ``d``
    (``scipy.stats.t`` quantile of n - 1 degrees of freedom)."""
    n = d.size
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)
    return mean, sd, mean - half, mean + half


def _t_p(test: Any, *args: np.ndarray, d: np.ndarray) -> float:
    """The two-sided p-value of ``test(*args)``: nan where all differences ``d`` are 0 (no
    test), 0 where they are one nonzero constant (an infinite t statistic)."""
    if not np.any(d != 0):
        return math.nan
    with warnings.catch_warnings():
        # constant differences: scipy warns of precision loss, the t statistic is infinite
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(test(*args).pvalue)


def paired_t(a: Any, b: Any, alpha: float = 0.05) -> dict[str, float]:
    """The paired difference ``a - b`` over seeds: ``a`` and ``b`` are 1-D arrays of the same
    n >= 2 seeds (``a[i]`` and ``b[i]`` from the same seed).

    Returns ``diff`` (the mean difference), ``lo``, ``hi`` (its two-sided ``1 - alpha`` t
    interval, ``scipy.stats.t`` with n - 1 degrees of freedom), ``p`` (the two-sided paired
    t-test, ``scipy.stats.ttest_rel``), ``wilcoxon_p`` (the Wilcoxon signed-rank test,
    ``scipy.stats.wilcoxon``, zero differences dropped), ``n`` and ``sd`` (the sample sd of
    the differences). Both p-values are nan where all differences are 0.
    """
    a, b = _pair("paired_t", a, b)
    alpha = _alpha("paired_t", alpha)
    stats = _lib("paired_t", "scipy.stats")
    d = a - b
    diff, sd, lo, hi = _t_summary(stats, d, 1 - alpha)
    return {"diff": diff, "lo": lo, "hi": hi, "p": _t_p(stats.ttest_rel, a, b, d=d),
            "wilcoxon_p": _t_p(stats.wilcoxon, a, b, d=d), "n": d.size, "sd": sd}


def one_sample_t(x: Any, alpha: float = 0.05) -> dict[str, float]:
    """One sample ``x`` (1-D, n >= 2 seeds) against 0: ``mean``, ``lo``, ``hi`` (its
    two-sided ``1 - alpha`` t interval, ``scipy.stats.t``), ``p`` (the two-sided one-sample
    t-test, ``scipy.stats.ttest_1samp``; nan where all values are 0), ``n`` and ``sd``."""
    x = _sample("one_sample_t", "x", x)
    alpha = _alpha("one_sample_t", alpha)
    stats = _lib("one_sample_t", "scipy.stats")
    mean, sd, lo, hi = _t_summary(stats, x, 1 - alpha)
    p = _t_p(lambda v: stats.ttest_1samp(v, 0.0), x, d=x)
    return {"mean": mean, "lo": lo, "hi": hi, "p": p, "n": x.size, "sd": sd}


_SIDES = ("less", "greater")


def one_sided_t(x: Any, value: float, alternative: str, alpha: float = 0.05) -> dict[str, float]:
    """A one-sided t-test of the mean of ``x`` (1-D, n >= 2 seeds) against ``value``: the
    alternative ``"less"`` (the mean is below ``value``: a bar not to exceed, e.g. at most half
    the control's collisions) or ``"greater"`` (above it: non-inferiority with ``value`` =
    ``-margin`` for a difference), by ``scipy.stats.ttest_1samp(x, value, alternative=...)``.

    Returns ``mean``, ``bound`` (the one-sided ``1 - alpha`` t bound of the mean: the upper
    one for ``"less"``, the lower for ``"greater"``; the test rejects exactly where it lies
    on the alternative's side of ``value``), ``p`` (nan where ``x`` is constant and equal to
    ``value``), ``n`` and ``sd``."""
    x = _sample("one_sided_t", "x", x)
    value = check_float("one_sided_t", "value", value)
    if alternative not in _SIDES:
        raise ValueError(f"one_sided_t.alternative must be one of {list(_SIDES)}, got "
                         f"{alternative!r}")
    alpha = _alpha("one_sided_t", alpha, hi=0.5)
    stats = _lib("one_sided_t", "scipy.stats")
    mean, sd, lo, hi = _t_summary(stats, x, 1 - 2 * alpha)
    p = _t_p(lambda v: stats.ttest_1samp(v, value, alternative=alternative), x, d=x - value)
    return {"mean": mean, "bound": hi if alternative == "less" else lo, "p": p, "n": x.size,
            "sd": sd}


def holm(pvalues: Mapping[str, float] | Sequence[float],
         alpha: float = 0.05) -> dict[str, Adjusted] | list[Adjusted]:
    """Holm's (1979) step-down correction of a family of p-values, by
    ``statsmodels.stats.multitest.multipletests(method="holm")``: it controls the
    family-wise error rate at ``alpha``.

    ``pvalues`` maps names to p-values (a dict comes back, the same keys in the same order)
    or is a sequence of them (a list comes back); each entry is an :class:`Adjusted`
    ``(p, reject)``. A nan p-value (a test that could not be run) comes back as
    ``(nan, False)`` and is not counted in the family.
    """
    alpha = _alpha("holm", alpha)
    if isinstance(pvalues, Mapping):
        keys: list[Any] = list(pvalues)
        values = list(pvalues.values())
        where = [f"[{k!r}]" for k in keys]
    elif isinstance(pvalues, (str, bytes)) or not hasattr(pvalues, "__iter__"):
        raise ValueError(f"holm.pvalues must be a mapping of names to p-values or a sequence "
                         f"of p-values, got {pvalues!r}")
    else:
        if isinstance(pvalues, np.ndarray) and pvalues.ndim != 1:
            raise ValueError(f"holm.pvalues must be a 1-D sequence of p-values, got shape "
                             f"{pvalues.shape}")
        keys = []
        values = pvalues.tolist() if isinstance(pvalues, np.ndarray) else list(pvalues)
        where = [f"[{i}]" for i in range(len(values))]
    ps = []
    for w, v in zip(where, values, strict=True):
        ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
        if ok and not math.isnan(v) and not 0.0 <= float(v) <= 1.0:
            ok = False
        if not ok:
            raise ValueError(f"holm.pvalues{w} must be a p-value in [0, 1] or nan, got {v!r}")
        ps.append(float(v))
    ps_arr = np.asarray(ps, dtype=np.float64)
    real = ~np.isnan(ps_arr)
    adjusted = np.full(ps_arr.shape, np.nan)
    reject = np.zeros(ps_arr.shape, dtype=bool)
    if real.any():
        multitest = _lib("holm", "statsmodels.stats.multitest")
        rej, p_adj, _, _ = multitest.multipletests(ps_arr[real], alpha=alpha, method="holm")
        adjusted[real], reject[real] = p_adj, rej
    out = [Adjusted(float(p), bool(r)) for p, r in zip(adjusted, reject, strict=True)]
    return dict(zip(keys, out, strict=True)) if isinstance(pvalues, Mapping) else out


def tost_paired(a: Any, b: Any, margin: float, alpha: float = 0.05) -> dict[str, Any]:
    """Equivalence of paired samples ``a`` and ``b`` (1-D, the same n >= 2 seeds) within
    ``±margin`` by Schuirmann's (1987) two one-sided tests, by
    ``statsmodels.stats.weightstats.ttost_paired(a, b, low=-margin, upp=margin)``: the null
    hypothesis is that the mean difference ``a - b`` lies outside ``(-margin, margin)``.

    Returns ``p`` (the larger of the two one-sided p-values), ``equivalent`` (``p < alpha``),
    ``margin``, ``diff`` (the mean difference), ``lo``, ``hi`` (its two-sided
    ``1 - 2 alpha`` t interval, 90% at ``alpha = 0.05``: the test says equivalent exactly
    where this interval lies inside ``(-margin, margin)``) and ``n``.
    """
    a, b = _pair("tost_paired", a, b)
    margin = check_float("tost_paired", "margin", margin, 0.0, lo_open=True)
    alpha = _alpha("tost_paired", alpha, hi=0.5)
    stats = _lib("tost_paired", "scipy.stats")
    weightstats = _lib("tost_paired", "statsmodels.stats.weightstats")
    with np.errstate(divide="ignore", invalid="ignore"):  # constant differences: t = ±inf
        p = float(weightstats.ttost_paired(a, b, -margin, margin)[0])
    diff, _, lo, hi = _t_summary(stats, a - b, 1 - 2 * alpha)
    return {"p": p, "equivalent": bool(p < alpha), "margin": margin, "diff": diff, "lo": lo,
            "hi": hi, "n": a.size}


# ----------------------------------------------------------------------------- over episodes

def wilson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Wilson's (1927) score interval ``(lo, hi)`` of a success probability from ``k``
    successes in ``n`` episodes, two-sided at level ``1 - alpha``, by
    ``statsmodels.stats.proportion.proportion_confint(method="wilson")``. Unlike the normal
    (Wald) interval it stays inside [0, 1] and is not empty at k = 0 or k = n."""
    n = check_int("wilson", "n", n, 1)
    k = check_int("wilson", "k", k, 0, n)
    alpha = _alpha("wilson", alpha)
    proportion = _lib("wilson", "statsmodels.stats.proportion")
    lo, hi = proportion.proportion_confint(k, n, alpha=alpha, method="wilson")
    return float(lo), float(hi)


# ----------------------------------------------------------------------------- over runs x tasks

def iqm(scores: Any) -> float:
    """The interquartile mean of a (runs, tasks) score array (1-D: one task): the mean of
    the middle 50% of all runs' scores on all tasks, the 25% trimmed mean, by
    ``rliable.metrics.aggregate_iqm`` (Agarwal et al. 2021)."""
    x = _scores("iqm", "scores", scores)
    metrics = _lib("iqm", "rliable.metrics")
    return float(metrics.aggregate_iqm(x))


BOOTSTRAP_REPS = 2000
"""Replicates of the stratified bootstrap where a caller names none (rliable's own default,
50000, would take about 40 s per interval on this project's 2-core machine)."""


def _seed_reps(owner: str, reps: Any, seed: Any) -> tuple[int, int]:
    reps = BOOTSTRAP_REPS if reps is None else reps
    return check_int(owner, "reps", reps, 1), check_int(owner, "seed", seed, 0, _SEED_MAX)


def iqm_interval(scores: Any, reps: int | None = None,
                 seed: int = 0) -> tuple[float, float, float]:
    """``(point, lo, hi)``: the interquartile mean of a (runs, tasks) score array (1-D: one
    task) and its 95% percentile interval by the stratified bootstrap (each of ``reps``
    replicates resamples the runs of every task with replacement; None:
    :data:`BOOTSTRAP_REPS`), by
    ``rliable.library.get_interval_estimates`` with ``rliable.metrics.aggregate_iqm``
    (Agarwal et al. 2021). Seeded by ``seed``: the same input, the same interval, bit for
    bit (numpy's global RNG is seeded for the bootstrap and restored after it)."""
    x = _scores("iqm_interval", "scores", scores)
    reps, seed = _seed_reps("iqm_interval", reps, seed)
    library = _lib("iqm_interval", "rliable.library")
    metrics = _lib("iqm_interval", "rliable.metrics")
    with _global_rng_seeded(seed):
        point, ci = library.get_interval_estimates(
            {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps)
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def probability_of_improvement(x: Any, y: Any, reps: int | None = None,
                               seed: int = 0) -> tuple[float, float, float]:
    """``(point, lo, hi)``: the probability of improvement P(X > Y) of algorithm X's
    (runs_x, tasks) scores ``x`` over Y's (runs_y, tasks) scores ``y`` (1-D: one task; the
    run counts may differ, the tasks must match): per task, the Mann-Whitney U statistic over
    runs_x * runs_y (ties count one half; 0.5 for identical scores), averaged over tasks,
    with its 95% percentile interval by the stratified bootstrap resampling the runs of
    ``x`` and ``y`` independently, by ``rliable.library.get_interval_estimates`` with
    ``rliable.metrics.probability_of_improvement`` (Agarwal et al. 2021). Seeded as
    :func:`iqm_interval`."""
    x = _scores("probability_of_improvement", "x", x)
    y = _scores("probability_of_improvement", "y", y)
    if y.shape[1] != x.shape[1]:
        raise ValueError(f"probability_of_improvement.y must have the tasks (columns) of x "
                         f"({x.shape[1]}), got shape {y.shape}")
    reps, seed = _seed_reps("probability_of_improvement", reps, seed)
    library = _lib("probability_of_improvement", "rliable.library")
    metrics = _lib("probability_of_improvement", "rliable.metrics")
    with _global_rng_seeded(seed):
        point, ci = library.get_interval_estimates(
            {"x_over_y": (x, y)},
            lambda sx, sy: np.array([metrics.probability_of_improvement(sx, sy)]), reps=reps)
    return (float(point["x_over_y"][0]), float(ci["x_over_y"][0, 0]),
            float(ci["x_over_y"][1, 0]))
