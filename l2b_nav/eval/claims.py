"""The claims of the paper (Sec. V-B) as rules over the data: each claim with its rule, the numbers,
the verdict (reproduced / not reproduced / reversed / not measured) and the figure behind it.

A rule compares groups of records (``eval.sources``) with the tests of ``eval.stats``; a claim with an
expected sign is reproduced when the difference has that sign and is significant, reversed when it is
significant the other way, not reproduced otherwise.
"""
from __future__ import annotations

import numpy as np

from .reference import PAPER_MIN_L2B_SUCCESS
from .sources import DENSITIES, Record, group
from .stats import compare_means, compare_rates, stat, two_proportion_z

#: claim 10: a difference in mean crowd delay below this (s per episode) counts as none, significant or not
CROWD_DELAY_FLOOR = 0.05


def verdict(diff: float | None, significant: bool, expected_sign: int) -> str:
    if diff is None:
        return "not measured"
    if significant and np.sign(diff) == expected_sign:
        return "reproduced"
    if significant:
        return "reversed"
    return "not reproduced"


def claims(records: list[Record], betas: list[float], scan: list[dict]) -> list[dict]:
    """Each claim of Sec. V-B: the rule, the numbers, the verdict and the figure behind it."""
    l2b, sarl = group(records, "l2b_sarl", 0.2), group(records, "sarl")
    out = []

    def add(text, rule, result, figure):
        out.append({"claim": text, "rule": rule, **result, "figure": figure})

    def rate_claim(a, b, ns, key, sign):
        c = compare_rates(a, b, ns, key)
        if c["diff"] is None:
            return {"verdict": "not measured", "evidence": "-"}
        sig = "significant" if c["significant"] else "not significant"
        return {"verdict": verdict(c["diff"], c["significant"], sign),
                "evidence": f"difference {c['diff']:+.3f} ({c['test']}, {sig})"}

    # Table I
    lows = {n: stat(l2b, n, "success") for n in DENSITIES}
    if all(lows.values()):
        ok = all(s["mean"] >= PAPER_MIN_L2B_SUCCESS for s in lows.values())
        res = {"verdict": "reproduced" if ok else "not reproduced",
               "evidence": ", ".join(f"N={n}: {s['mean']:.3f}" for n, s in lows.items())}
    else:
        res = {"verdict": "not measured", "evidence": "no L2B-SARL β=0.2 test table"}
    add("L2B-SARL succeeds often regardless of N", f"success ≥ {PAPER_MIN_L2B_SUCCESS:.3f} (the paper's lowest) "
        "at every N", res, "Table I")
    add("SARL degrades as the crowd gets denser", "SARL success at N=5 minus N=20 > 0, significant",
        rate_claim([_only(r, "5") for r in sarl], [_only(r, "20", "5") for r in sarl], ["5"], "success", 1)
        if sarl else {"verdict": "not measured", "evidence": "no SARL test table"}, "Table I")
    add("SARL times out in crowds; L2B-SARL's timeout rate is extremely low", "timeout rate of SARL minus L2B-SARL "
        "over N=15, 20 > 0, significant", rate_claim(sarl, l2b, ["15", "20"], "timeout", 1), "Table I")
    c = compare_rates(l2b, sarl, DENSITIES, "collision")
    if c["diff"] is None:
        res = {"verdict": "not measured", "evidence": "-"}
    else:
        v = verdict(c["diff"], c["significant"], 1)
        if v == "reproduced" and c["diff"] > 0.05:
            v = "not reproduced"
        res = {"verdict": v, "evidence": f"difference {c['diff']:+.3f} ({c['test']}, "
                                         f"{'significant' if c['significant'] else 'not significant'})"}
    add("…at the cost of a small increase of collisions", "collision rate of L2B-SARL minus SARL over all N in "
        "(0, 0.05], significant (fewer collisions, significant: reversed)", res, "Table I")
    times = [(stat(l2b, n, "time"), stat(sarl, n, "time")) for n in DENSITIES]
    if all(a and b for a, b in times):
        ta, tb = np.mean([a["mean"] for a, _ in times]), np.mean([b["mean"] for _, b in times])
        rel = (ta - tb) / tb
        res = {"verdict": "reproduced" if abs(rel) <= 0.10 else "not reproduced",
               "evidence": f"mean time {ta:.2f} s vs SARL {tb:.2f} s ({100 * rel:+.1f} %)"}
    else:
        res = {"verdict": "not measured", "evidence": "-"}
    add("Navigation time of successful episodes is comparable", "mean time over N of L2B-SARL within ± 10 % of "
        "SARL's", res, "Table I")
    # Fig. 4
    shapes = []
    for beta in betas:
        f = [stat(group(records, "l2b_sarl", beta), n, "beep_frequency") for n in DENSITIES]
        if all(f):
            m = [s["mean"] for s in f]
            shapes.append((beta, m[0] < m[1] < m[2] and m[3] < m[2], m[3] > m[2]))
    if shapes:
        ok = all(s[1] for s in shapes)
        v = "reproduced" if ok else ("reversed" if all(s[2] for s in shapes) else "not reproduced")
        res = {"verdict": v, "evidence": "; ".join(f"β={b:g}: {'yes' if s else 'no'}" for b, s, _ in shapes)}
    else:
        res = {"verdict": "not measured", "evidence": "-"}
    add("Beep frequency is not monotonic in N: it rises from N=5 to 15 and is lower at N=20, for every β",
        "mean over seeds f(5) < f(10) < f(15) and f(20) < f(15) for every β (f(20) > f(15) for every β: reversed)",
        res, "Fig. 4a")
    mins = [stat(group(records, "l2b_sarl", b), n, "success") for b in betas for n in DENSITIES]
    mins = [s["mean"] for s in mins if s]
    add("Success stays high for every β", f"mean success ≥ {PAPER_MIN_L2B_SUCCESS:.3f} for every β and N",
        {"verdict": ("reproduced" if min(mins) >= PAPER_MIN_L2B_SUCCESS else "not reproduced") if mins
         else "not measured", "evidence": f"lowest {min(mins):.3f}" if mins else "-"}, "Fig. 4b")
    if len(betas) >= 2:
        lo, hi = group(records, "l2b_sarl", min(betas)), group(records, "l2b_sarl", max(betas))
        pair = f"β={min(betas):g} minus β={max(betas):g}"
        add("At N=15, success increases as β becomes lower", f"success {pair} at N=15 > 0, significant",
            rate_claim(lo, hi, ["15"], "success", 1), "Fig. 4b")
        add("At N=20, success decreases as β becomes lower", f"success {pair} at N=20 < 0, significant",
            rate_claim(lo, hi, ["20"], "success", -1), "Fig. 4b")
        c = compare_means(lo, hi, DENSITIES, "crowd_delay")
        if c["diff"] is None:
            res = {"verdict": "not measured", "evidence": "no crowd_delay in these eval JSON files"}
        else:
            v = verdict(c["diff"], bool(c["significant"]), 1)
            if abs(c["diff"]) < CROWD_DELAY_FLOOR:  # a difference this small is no harm to anyone's walk
                v = "not reproduced"
            elif c["significant"] is None:  # no spread to test it against
                v = "not measured"
            tested = ("untested" if c["significant"] is None
                      else "significant" if c["significant"] else "not significant")
            res = {"verdict": v, "evidence": f"crowd delay {c['a']:.2f} vs {c['b']:.2f} s per episode, difference "
                                             f"{c['diff']:+.3f} s ({c['test']}, {tested})"}
        add("Frequent path clearing harms the crowd flow (Sec. III)", f"mean crowd delay over N, {pair}, higher by "
            f"at least {CROWD_DELAY_FLOOR:g} s per episode, significant (as much lower, significant: reversed)",
            res, "crowd cost")
    # Fig. 5
    path = [(stat(sarl, n, "path_length"), stat(l2b, n, "path_length")) for n in ("15", "20")]
    if all(a and b for a, b in path):
        pa, pb = np.mean([a["mean"] for a, _ in path]), np.mean([b["mean"] for _, b in path])
        rel = (pa - pb) / pb
        v = "reproduced" if rel > 0.05 else ("reversed" if rel < -0.05 else "not reproduced")
        res = {"verdict": v, "evidence": f"mean path length at N=15, 20: SARL {pa:.2f} m, L2B-SARL {pb:.2f} m "
                                         f"({100 * rel:+.1f} %)"}
    else:
        res = {"verdict": "not measured", "evidence": "-"}
    add("SARL's paths are roundabout in crowds (N=15, 20), L2B-SARL goes through", "SARL's mean path length of "
        "successful episodes more than 5 % longer (5 % shorter: reversed)", res, "Fig. 5")
    # Fig. 6
    if scan:
        fr = np.array([e["beep_fraction"] for e in scan])
        top = fr >= np.quantile(fr, 0.75)
        coll = np.array([e["outcome"] == "collision" for e in scan])
        ca, na, cb, nb = int(coll[top].sum()), int(top.sum()), int(coll[~top].sum()), int((~top).sum())
        if na and nb:
            se, crit, _ = two_proportion_z(ca, na, cb, nb)
            diff = ca / na - cb / nb
            sig = se > 0 and abs(diff) > crit * se
            res = {"verdict": verdict(diff, sig, 1),
                   "evidence": f"collisions {ca}/{na} in the top quarter of beep fraction vs {cb}/{nb} in the rest "
                               f"({'significant' if sig else 'not significant'}, two-proportion z test)"}
        else:
            res = {"verdict": "not measured", "evidence": "-"}
        add("Too much path clearing ends in collisions", "collision rate of the N=20 scan episodes in the top quarter "
            "of beep fraction minus the rest > 0, significant", res, "Fig. 6")
    return out


def _only(rec: Record, n: str, as_n: str | None = None) -> Record:
    """``rec`` with only density n (renamed as_n): compares one density of a group with another."""
    return Record(**{**rec.__dict__, "rows": {as_n or n: rec.rows[n]} if n in rec.rows else {}})
