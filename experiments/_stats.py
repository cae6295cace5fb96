"""Table cells and doc writing shared by the experiment scripts (reproduce, compare, sensors);
the statistics themselves are :mod:`neffer.evaluation.statistics`' (scipy, statsmodels,
rliable)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats

from neffer.evaluation.statistics import iqm_interval, paired_t


def ms(x) -> str:
    """``mean ± sd`` (sample sd) of a sequence, 3 significant digits."""
    x = np.asarray(x, dtype=float)
    return f"{x.mean():.3g} ± {x.std(ddof=1) if len(x) > 1 else 0.0:.2g}"


def cell(text: str) -> str:
    """Text for a markdown table cell (a literal | would end the cell)."""
    return text.replace("|", "\\|")


def paired(a, b) -> dict[str, float]:
    """Paired comparison over seeds: mean difference a - b, its 95% t interval, the paired
    t-test and the Wilcoxon signed-rank p-values (nan where all differences are 0), from
    :func:`neffer.evaluation.statistics.paired_t`."""
    c = paired_t(a, b)
    return {"diff": c["diff"], "lo": c["lo"], "hi": c["hi"], "t_p": c["p"],
            "w_p": c["wilcoxon_p"]}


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


def ms_iqm(x) -> str:
    """A table cell: ``mean ± sd; IQM q [lo, hi]`` (:func:`ms`; the IQM over runs with its 95%
    stratified-bootstrap interval, rliable's: :func:`neffer.evaluation.statistics.iqm_interval`)."""
    q, lo, hi = iqm_interval(np.asarray(x, float)[:, None])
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
