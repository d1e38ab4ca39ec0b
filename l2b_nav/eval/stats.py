"""Statistics of the paper report: intervals over seeds (Wilson for one model's cases, Student t over
seeds), the comparisons of two groups of models (Welch's t over seeds, else a z test on the pooled cases
or the rows' intervals), the two-proportion z test and McNemar's paired test.

A group is a list of records with ``rows``: N -> a table row (``eval.sources.Record``); nothing here reads
files or knows the claims.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..sim.metrics import wilson

__all__ = ["T95", "t95", "wilson", "stat", "per_seed", "welch", "two_proportion_z", "compare", "compare_rates",
           "compare_means", "mcnemar", "MCNEMAR_EXACT_BELOW"]

#: two-sided 95 % Student t quantiles by degrees of freedom (intervals over seeds)
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
       12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042}
RATES = ("success", "collision", "timeout")


def t95(df: int) -> float:
    """The two-sided 95 % t quantile for ``df`` degrees of freedom (the next lower tabulated df: conservative)."""
    keys = [k for k in T95 if k <= df]
    return T95[max(keys)] if keys else T95[1]


def stat(recs: list, n: str, key: str) -> dict | None:
    """Mean over seeds of rows[n][key] with its spread; rates get a 95 % interval (Wilson for one
    seed, Student t over seeds otherwise)."""
    vals = [r.rows[n][key] for r in recs if n in r.rows and r.rows[n].get(key) is not None]
    if not vals:
        return None
    mean = float(np.mean(vals))
    out = {"mean": mean, "min": float(min(vals)), "max": float(max(vals)), "k": len(vals),
           "cases": sum(r.rows[n]["cases"] for r in recs if n in r.rows)}
    if len(vals) == 1 and key in RATES:
        out["ci"] = wilson(mean, out["cases"])
    elif len(vals) > 1:
        half = t95(len(vals) - 1) * float(np.std(vals, ddof=1)) / math.sqrt(len(vals))
        out["ci"] = [mean - half, mean + half]
        if key in RATES:  # a rate's interval stays inside [0, 1]
            out["ci"] = [max(0.0, out["ci"][0]), min(1.0, out["ci"][1])]
    return out


def per_seed(recs: list, ns: list[str], key: str) -> list[float]:
    """Each seed's mean of rows[n][key] over the densities ``ns`` (seeds lacking a row or its key are left out)."""
    return [float(np.mean([r.rows[n][key] for n in ns])) for r in recs
            if all(r.rows.get(n, {}).get(key) is not None for n in ns)]


def welch(sa: list[float], sb: list[float]) -> tuple[float, float, str]:
    """(se of the difference of means, its 95 % critical value, the test's name): Welch's t over seeds."""
    va, vb = np.var(sa, ddof=1) / len(sa), np.var(sb, ddof=1) / len(sb)
    df = (va + vb) ** 2 / max(va ** 2 / (len(sa) - 1) + vb ** 2 / (len(sb) - 1), 1e-300)
    return math.sqrt(va + vb), t95(int(df)), f"Welch t over seeds ({len(sa)} vs {len(sb)})"


def two_proportion_z(ha: float, na: int, hb: float, nb: int) -> tuple[float, float, str]:
    """(se of the difference of two rates under their pooled rate, 1.96, the test's name): ``ha`` of ``na``
    episodes against ``hb`` of ``nb``."""
    p = (ha + hb) / (na + nb)
    se = math.sqrt(max(p * (1 - p) * (1 / na + 1 / nb), 0.0))
    return se, 1.96, f"two-proportion z test ({na} vs {nb} episodes)"


def compare(a: list, b: list, ns: list[str], key: str, one_seed: Callable) -> dict:
    """Group a minus group b of the per-seed means of ``key`` over densities ``ns`` (``diff``, and the two means
    ``a`` and ``b``); significant at 95 %: Welch's t over seeds when both groups have >= 2 seeds, else
    ``one_seed(a, b)`` = (se, critical value, test name), or None where that cannot test (``significant`` None)."""
    sa, sb = per_seed(a, ns, key), per_seed(b, ns, key)
    if not sa or not sb:
        return {"diff": None}
    means = {"a": float(np.mean(sa)), "b": float(np.mean(sb))}
    diff = means["a"] - means["b"]
    tested = welch(sa, sb) if len(sa) >= 2 and len(sb) >= 2 else one_seed(a, b)
    if tested is None:
        return {"diff": diff, **means, "se": None, "significant": None, "test": f"no {key}_ci95 in the rows"}
    se, crit, test = tested
    significant = abs(diff) > crit * se if se > 0 else diff != 0
    return {"diff": diff, **means, "se": se, "significant": bool(significant), "test": test}


def compare_rates(a: list, b: list, ns: list[str], key: str) -> dict:
    """Rate of ``key`` in group a minus group b over densities ``ns`` (:func:`compare`); with fewer than 2 seeds
    a side, a two-proportion z test on the pooled cases."""
    def pooled(recs):
        hits = sum(r.rows[n][key] * r.rows[n]["cases"] for r in recs for n in ns if n in r.rows)
        cases = sum(r.rows[n]["cases"] for r in recs for n in ns if n in r.rows)
        return hits, cases

    return compare(a, b, ns, key, lambda a, b: two_proportion_z(*pooled(a), *pooled(b)))


def compare_means(a: list, b: list, ns: list[str], key: str) -> dict:
    """Mean of ``key`` (a per-episode mean such as ``crowd_delay``) in group a minus group b over densities ``ns``
    (:func:`compare`); with fewer than 2 seeds a side, a z test with each row's standard error from its
    ``<key>_ci95`` (normal interval of the episodes); rows without one leave it untested."""
    def var_of_mean(recs):  # of the mean over seeds and densities, from each row's interval
        cis = [r.rows[n].get(f"{key}_ci95") for r in recs for n in ns if n in r.rows]
        if not cis or any(ci is None for ci in cis):
            return None
        return sum(((hi - lo) / (2 * 1.96)) ** 2 for lo, hi in cis) / len(cis) ** 2

    def z_test(a, b):
        va, vb = var_of_mean(a), var_of_mean(b)
        return None if va is None or vb is None else (math.sqrt(va + vb), 1.96, "z test from the rows' 95 % intervals")

    return compare(a, b, ns, key, z_test)


#: McNemar's test is exact (binomial) below this many discordant pairs, else chi-square with continuity correction
MCNEMAR_EXACT_BELOW = 25


def mcnemar(a: Sequence, b: Sequence, hit: Callable = bool, alpha: float = 0.05) -> dict:
    """McNemar's paired test of two lists of per-case outcomes of the same cases (``a[i]`` and ``b[i]``: case i
    under two models). ``hit(outcome)`` says whether an outcome counts (default ``bool``; e.g.
    ``lambda o: o == "success"`` for outcome names). Only the discordant cases count: ``b10`` where a hits and
    b does not, ``b01`` the reverse. With fewer than :data:`MCNEMAR_EXACT_BELOW` of them, the exact two-sided
    binomial test of ``b10`` in ``b10 + b01`` at p = 1/2; else the chi-square statistic with continuity
    correction ``(|b10 - b01| - 1)^2 / (b10 + b01)`` on one degree of freedom. Returns the counts, the
    ``statistic`` (None for the exact test), ``p``, ``significant`` (p < ``alpha``) and the test's name."""
    if len(a) != len(b):
        raise ValueError(f"McNemar's test pairs case by case: {len(a)} outcomes against {len(b)}")
    ha, hb = [bool(hit(x)) for x in a], [bool(hit(x)) for x in b]
    b10 = sum(x and not y for x, y in zip(ha, hb))
    b01 = sum(y and not x for x, y in zip(ha, hb))
    n = b10 + b01
    if n == 0:
        p, statistic, test = 1.0, None, "McNemar: no discordant cases"
    elif n < MCNEMAR_EXACT_BELOW:
        k = min(b10, b01)
        p = min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n)
        statistic, test = None, f"McNemar exact binomial ({b10} vs {b01} discordant)"
    else:
        statistic = (abs(b10 - b01) - 1) ** 2 / n
        p = math.erfc(math.sqrt(statistic / 2.0))  # chi-square survival function, 1 degree of freedom
        test = f"McNemar chi-square with continuity correction ({b10} vs {b01} discordant)"
    return {"b10": b10, "b01": b01, "discordant": n, "cases": len(ha), "statistic": statistic, "p": p,
            "significant": p < alpha, "test": test}
