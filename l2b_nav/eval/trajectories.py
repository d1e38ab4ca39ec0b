"""The episodes of Fig. 5 and 6, re-run from the model files the tables name (``Record.model_path``): the
choice of the test cases shown, by the rules in :func:`pick_fig5` and :func:`scan_fig6` (written to
``trajectories.json`` with the episodes)."""
from __future__ import annotations

import numpy as np

from .sources import DENSITIES, Record


def _planner(rec: Record):
    from ..learn.planner import load_planner

    return load_planner(rec.policy, None, rec.model_path, num_threads=1)


def episode(rec: Record, planner, n: int, case: int, record: bool) -> dict:
    from .runner import episode_env, run_case

    world = run_case(planner, episode_env(planner, n), case, "test", record=record)
    m = world.metrics
    out = {"policy": rec.policy, "beta": rec.beta, "model_sha256": rec.sha, "seed": rec.seed, "stream": "test",
           "case": case, "N": n, "outcome": m.outcome, "time": round(m.time, 3), "steps": m.steps, "beeps": m.beeps,
           "beep_fraction": m.beeps / max(1, m.steps)}
    if record:
        out["env"] = world.cfg.to_dict()
        out["goal"] = [round(float(x), 3) for x in world.robot_goal]
        out["trajectory"] = [[round(float(t), 3), np.round(p, 3).tolist(), np.round(h, 3).tolist(), bool(b)]
                             for t, p, h, b in m.trajectory]
    return out


def pick_fig5(l2b: Record, sarl: Record, search: int) -> list[dict]:
    """Per N, the first test case that both policies finish successfully and in which L2B-SARL beeps
    at least once (case 0 when none of the first ``search`` qualifies)."""
    pl, ps = _planner(l2b), _planner(sarl)
    out = []
    for n in map(int, DENSITIES):
        chosen = 0
        for k in range(search):
            a = episode(l2b, pl, n, k, False)
            if a["outcome"] == "success" and a["beeps"] > 0 and episode(sarl, ps, n, k, False)["outcome"] == "success":
                chosen = k
                break
        out += [{**episode(l2b, pl, n, chosen, True), "figure": "fig5"},
                {**episode(sarl, ps, n, chosen, True), "figure": "fig5"}]
    return out


def scan_fig6(high: Record, balanced: Record, cases: int) -> tuple[list[dict], list[dict]]:
    """N = 20 test cases 0..cases-1 with the lowest-beta model and the beta = 0.2 model. (a) high APC:
    among the episodes of both models in the top quarter of beep fraction, the collision with the
    most beeps (the episode with the most beeps when none collided); (b) balanced: the beta = 0.2
    success with beeps whose beep fraction is nearest the median of those successes."""
    scan = []
    for rec in [high] + ([balanced] if balanced.sha != high.sha else []):
        planner = _planner(rec)
        scan += [{**episode(rec, planner, 20, k, False), "model": rec.source} for k in range(cases)]
    top = np.quantile([e["beep_fraction"] for e in scan], 0.75)
    hi = [e for e in scan if e["beep_fraction"] >= top]
    coll = [e for e in hi if e["outcome"] == "collision"]
    a = max(coll or hi, key=lambda e: e["beep_fraction"])
    ok = [e for e in scan if e["model_sha256"] == balanced.sha and e["outcome"] == "success" and e["beeps"] > 0]
    median = float(np.median([e["beep_fraction"] for e in ok])) if ok else 0.0
    b = min(ok, key=lambda e: abs(e["beep_fraction"] - median)) if ok else scan[-1]
    picked = []
    by_sha = {high.sha: high, balanced.sha: balanced}
    for tag, e, rec in (("fig6a", a, by_sha[a["model_sha256"]]), ("fig6b", b, balanced)):
        picked.append({**episode(rec, _planner(rec), 20, e["case"], True), "figure": tag})
    return picked, scan
