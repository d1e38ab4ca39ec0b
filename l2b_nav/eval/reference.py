"""The paper's published numbers (Table I of Nishimura & Yonetani, IROS 2020) and the learning issue's
quality bar against them. Data only: every report module reads them from here."""
from __future__ import annotations

#: Paper Table I: N -> (success, collision, timeout, time)
PAPER = {
    "l2b_sarl": {"20": (0.906, 0.094, 0.000, 13.85), "15": (0.880, 0.118, 0.002, 11.60),
                 "10": (0.904, 0.086, 0.004, 11.31), "5": (0.978, 0.020, 0.002, 10.14)},
    "sarl": {"20": (0.700, 0.184, 0.116, 13.50), "15": (0.778, 0.064, 0.158, 12.43),
             "10": (0.922, 0.046, 0.032, 11.91), "5": (0.966, 0.032, 0.002, 10.09)},
}

#: "high success" in the paper: its lowest L2B-SARL success over N (0.880)
PAPER_MIN_L2B_SUCCESS = min(v[0] for v in PAPER["l2b_sarl"].values())

#: The learning issue's quality bar per density, against the paper's L2B-SARL row
BAR = {"success_min": 0.95, "timeout_max": 0.01, "time_over_paper_max": 1.10}


def bar_checks(result: dict) -> dict[str, bool]:
    """Which quality-bar criteria ``result`` meets: success >= 0.95, collision <= the paper's,
    timeout <= 0.01 and time <= 1.1 x the paper's, at each density the paper reports."""
    checks = {}
    for n, (_s, collision, _t, time) in PAPER["l2b_sarl"].items():
        row = result.get(n)
        if row is None:
            continue
        checks[f"success@{n}"] = row["success"] >= BAR["success_min"]
        checks[f"collision@{n}"] = row["collision"] <= collision
        checks[f"timeout@{n}"] = row["timeout"] <= BAR["timeout_max"]
        checks[f"time@{n}"] = row["time"] is not None and row["time"] <= BAR["time_over_paper_max"] * time
    return checks
