"""Aggregate per-episode metrics into the paper's Table I figures (design doc §3.2)."""
from __future__ import annotations

import math

import numpy as np


def summarize(episodes: list[dict]) -> dict:
    """episodes: dicts with outcome, time, steps, beeps, discomfort_steps, min_separation, path_length."""
    n = len(episodes)
    if n == 0:
        raise ValueError("no episodes to summarise")
    outcomes = [e["outcome"] for e in episodes]
    succ = [e for e in episodes if e["outcome"] == "success"]
    steps = sum(e["steps"] for e in episodes)
    seps = [e["min_separation"] for e in episodes if math.isfinite(e["min_separation"])]
    rate = {k: outcomes.count(k) / n for k in ("success", "collision", "timeout")}
    return {
        **rate,
        "time": float(np.mean([e["time"] for e in succ])) if succ else None,
        "beep_frequency": sum(e["beeps"] for e in episodes) / max(steps, 1),
        "discomfort_frequency": sum(e["discomfort_steps"] for e in episodes) / max(steps, 1),
        "min_separation": float(np.mean(seps)) if seps else None,
        "path_length": float(np.mean([e["path_length"] for e in succ])) if succ else None,
        "cases": n,
        "success_ci95": wilson(rate["success"], n),
        **crowd_cost(episodes),
    }


def crowd_cost(episodes: list[dict]) -> dict:
    """The crowd's cost per episode: ``human_overlaps`` (pedestrian pairs overlapping, summed over
    the steps), ``reactions`` (pedestrians reacting to a beep, summed over the steps) and
    ``crowd_delay`` (mean extra seconds to the pedestrians' goals, ``sim.crowd_cost``), each the mean
    over episodes, with a normal 95 % interval for the delay. Keys absent from an episode are left out."""
    out = {}
    for key in ("human_overlaps", "reactions", "crowd_delay"):
        values = [e.get(key) for e in episodes]
        if values and all(v is not None for v in values):
            out[key] = float(np.mean(values))
            if key == "crowd_delay":
                out["crowd_delay_ci95"] = mean_ci(values)
    return out


def mean_ci(values, z: float = 1.96) -> list[float]:
    """Normal-approximation 95 % interval of the mean of ``values``."""
    x = np.asarray(values, dtype=float)
    half = z * float(x.std(ddof=1)) / math.sqrt(len(x)) if len(x) > 1 else 0.0
    return [round(float(x.mean()) - half, 4), round(float(x.mean()) + half, 4)]


def density_rows(table: dict) -> dict:
    """The per-density rows of an eval table (keys "5", "10", ...), without its other keys."""
    return {k: v for k, v in table.items() if k.isdigit()}


def selection_score(table: dict) -> float:
    """Mean success minus 0.01 x mean time (s) over the densities of ``table``: what training
    validation maximises. The time is averaged over densities with a success; 25 s if none has."""
    rows = list(density_rows(table).values())
    times = [r["time"] for r in rows if r["time"] is not None]
    return float(np.mean([r["success"] for r in rows]) - 0.01 * (np.mean(times) if times else 25.0))


def wilson(p: float, n: int, z: float = 1.96) -> list[float]:
    """95 % Wilson score interval of a rate p over n cases."""
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]


def episode_dict(case: int, metrics) -> dict:
    return {"case": case, "outcome": metrics.outcome, "time": metrics.time, "steps": metrics.steps,
            "beeps": metrics.beeps, "discomfort_steps": metrics.discomfort_steps,
            "min_separation": metrics.min_separation, "path_length": metrics.path_length,
            "human_overlaps": metrics.human_overlaps, "reactions": metrics.reactions,
            "crowd_delay": metrics.crowd_delay}


def format_table(result: dict, title: str = "") -> str:
    """Text table in the layout of the paper's Table I plus beep and discomfort frequency."""
    lines = [title] if title else []
    lines.append(f"{'N':>3} {'Success':>8} {'Collision':>9} {'Timeout':>8} {'Time':>7} {'Beep%':>6} "
                 f"{'Disc%':>6} {'cases':>6}")
    keys = sorted((k for k in result if k.isdigit()), key=int, reverse=True)
    for k in keys:
        r = result[k]
        t = f"{r['time']:.2f}" if r["time"] is not None else "-"
        lines.append(f"{k:>3} {r['success']:8.3f} {r['collision']:9.3f} {r['timeout']:8.3f} {t:>7} "
                     f"{100 * r['beep_frequency']:6.2f} {100 * r['discomfort_frequency']:6.2f} {r['cases']:6d}")
    return "\n".join(lines)
