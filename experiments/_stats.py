"""Statistics, table cells and doc writing shared by the experiment scripts (reproduce,
compare)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats


def ms(x) -> str:
    """``mean ± sd`` (sample sd) of a sequence, 3 significant digits."""
    x = np.asarray(x, dtype=float)
    return f"{x.mean():.3g} ± {x.std(ddof=1) if len(x) > 1 else 0.0:.2g}"


def cell(text: str) -> str:
    """Text for a markdown table cell (a literal | would end the cell)."""
    return text.replace("|", "\\|")


def bootstrap_ci(x, n_boot: int = 10000) -> tuple[float, float]:
    """95% bootstrap interval of the mean of ``x`` (seeded: the same data, the same CI)."""
    x = np.asarray(x, float)
    rng = np.random.default_rng(0)
    boot = rng.choice(x, size=(n_boot, len(x)), replace=True).mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(lo), float(hi)


def paired(a, b, n_boot: int = 10000) -> dict[str, float]:
    """Paired comparison over seeds: mean difference a - b, its bootstrap 95% interval, the
    paired t-test and the Wilcoxon signed-rank p-values (nan where all differences are 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = a - b
    lo, hi = bootstrap_ci(d, n_boot)
    if len(d) > 1 and np.any(d != 0):
        t_p = float(stats.ttest_rel(a, b).pvalue)
        w_p = float(stats.wilcoxon(a, b).pvalue)
    else:
        t_p = w_p = float("nan")
    return {"diff": float(d.mean()), "lo": lo, "hi": hi, "t_p": t_p, "w_p": w_p}


def detectable_effect(n: int, alpha: float = 0.05, power: float = 0.8) -> float:
    """The smallest standardised paired effect (mean difference / sd of the differences) that
    a two-sided paired t-test on ``n`` pairs detects with probability ``power`` at level
    ``alpha`` (exact, from the noncentral t distribution)."""
    from scipy.optimize import brentq

    if n < 3:
        return float("inf")  # one degree of freedom: no finite effect reaches 80% power
    df = n - 1
    crit = stats.t.ppf(1 - alpha / 2, df)

    def short(d: float) -> float:
        nc = d * np.sqrt(n)
        low = np.nan_to_num(stats.nct.cdf(-crit, df, nc))  # the far tail, ~0 (nan far out)
        return stats.nct.sf(crit, df, nc) + low - power

    return float(brentq(short, 1e-3, 20.0))


def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50% of the scores (``scipy.stats.trim_mean``
    cutting 25% at each end), the RL field's robust aggregate (Agarwal et al. 2021,
    ``rliable``)."""
    return float(stats.trim_mean(np.asarray(x, float).ravel(), 0.25))


def stratified_iqm(scores, n_boot: int = 10000, seed: int = 0) -> tuple[float, float, float]:
    """IQM of ``scores`` (runs, tasks) and its 95% percentile interval by the stratified
    bootstrap: each replicate resamples the runs of every task (column) with replacement, on
    its own, and takes the IQM of all of them, as ``rliable``'s ``StratifiedBootstrap``
    (seeded: the same data, the same interval)."""
    x = np.asarray(scores, float)
    x = x[:, None] if x.ndim == 1 else x
    runs, tasks = x.shape
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, runs, size=(n_boot, runs, tasks))
    boot = stats.trim_mean(np.take_along_axis(x[None], pick, axis=1).reshape(n_boot, -1),
                           0.25, axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return iqm(x), float(lo), float(hi)


def iqm_ci(x, n_boot: int = 10000) -> tuple[float, float, float]:
    """IQM of one task's scores over runs and its 95% bootstrap interval
    (:func:`stratified_iqm` of one column)."""
    return stratified_iqm(np.asarray(x, float)[:, None], n_boot)


def ms_iqm(x) -> str:
    """A table cell: ``mean ± sd; IQM q [lo, hi]`` (:func:`ms`, :func:`iqm_ci`)."""
    q, lo, hi = iqm_ci(x)
    return f"{ms(x)}; IQM {q:.3g} [{lo:.3g}, {hi:.3g}]"


MARKER = "<!-- discussion -->"
"""Below this line a generated doc holds its hand-written discussion, kept on regeneration."""


def write_doc_keeping_discussion(doc: Path, lines: list[str]) -> None:
    """Write the generated ``lines`` to ``doc``, keeping the discussion below :data:`MARKER`
    of the doc already there."""
    old = doc.read_text() if doc.exists() else ""
    discussion = old.split(MARKER, 1)[1] if MARKER in old else "\n(no discussion yet)\n"
    doc.write_text("\n".join(lines) + f"\n{MARKER}{discussion}")
    print(f"wrote {doc}")
