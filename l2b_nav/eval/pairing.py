"""Pair two sets of evaluation tables case by case (``report --pair BEFORE AFTER``).

A table with per-case ``outcomes`` (``eval --json``, ``robustness --json``) is keyed by the model's sha256, the
world (its reaction and compliance, and its sensing keys or ``robot_visible`` where set), the case stream, the
first case, the decision guards (``stall_window``, ``goal_tiebreak``) and N.
Every key found on both sides is paired with McNemar's test on success (``stats.mcnemar``): a change that leaves
every case's outcome is 0 discordant, and "no success rate falls significantly" reads off the last column.
"""
from __future__ import annotations

import json
from pathlib import Path

from .stats import mcnemar

#: the world every table is in unless it says otherwise (the paper's)
DEFAULT_WORLD = {"reaction": "evac", "compliance": 1.0}


def _env_set(value) -> dict:
    """A table's env changes: a dict (robustness), or ``eval``'s list of ``key=value`` strings."""
    if isinstance(value, dict):
        return dict(value)
    out = {}
    for item in value or []:
        key, _, raw = str(item).partition("=")
        out[key] = float(raw) if key == "compliance" else raw
    return out


def world_name(env_set: dict) -> str:
    """``<reaction>_c<compliance>``, with ``nobody`` for compliance 0 (the names of ``robustness``'s grid)."""
    world = {**DEFAULT_WORLD, **env_set}
    compliance = float(world["compliance"])
    base = f"{'nobody' if compliance == 0.0 else world['reaction']}_c{compliance}"
    return base + "".join(f"+{k}={world[k]}" for k in SEEN_KEYS if k in env_set and str(env_set[k]) != SEEN_KEYS[k])


#: the other keys a grid world changes (issue 39: what the robot's sensor gives, a crowd that sees the robot), with
#: their defaults as ``eval --env-set`` writes them: a world that sets one is another world
SEEN_KEYS = {"sensor_range": "0.0", "fov": "360.0", "occlusion": "False", "position_noise": "0.0",
             "miss_rate": "0.0", "robot_visible": "False"}


def tables(data: dict) -> dict[tuple, list[str]]:
    """(model sha256, world, stream, first case, guards, N) -> the outcome of each case, for one JSON file."""
    from .robustness import WORLDS

    sha, stream, first = data.get("model_sha256"), data.get("stream", "test"), int(data.get("first_case", 0))
    guards = (data.get("stall_window"), data.get("goal_tiebreak"))
    if "worlds" in data:
        worlds = {world_name(_env_set(w.get("env_set"))): w for w in data["worlds"].values()}
    elif "world" in data:
        worlds = {world_name(WORLDS[data["world"]][0]): data}
    else:
        worlds = {world_name(_env_set(data.get("env_set"))): data}
    out = {}
    for world, rows in worlds.items():
        for n, row in rows.items():
            if n.isdigit() and isinstance(row, dict) and "outcomes" in row:
                out[(sha, world, stream, first, guards, int(n))] = row["outcomes"]
    return out


def load(path: Path) -> dict[tuple, list[str]]:
    """The tables of a JSON file, or of every JSON file directly in a folder."""
    files = sorted(path.glob("*.json")) if path.is_dir() else [path]
    out: dict[tuple, list[str]] = {}
    for file in files:
        try:
            data = json.loads(file.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"cannot read evaluation JSON {file}: {exc}") from None
        if isinstance(data, dict):
            out.update(tables(data))
    if not out:
        raise ValueError(f"{path} holds no table with per-case outcomes (eval or robustness --json since issue 36)")
    return out


def pair(before: dict, after: dict) -> list[dict]:
    """One row per key on both sides: success before and after, the discordant cases and McNemar's p."""
    rows = []
    for key in sorted(set(before) & set(after), key=lambda k: (str(k[0]), k[1], k[2], k[3], str(k[4]), k[5])):
        a, b = before[key], after[key]
        if len(a) != len(b):
            raise ValueError(f"{key[1]} N = {key[5]}: {len(a)} cases before against {len(b)} after; evaluate the "
                             "same --cases")
        test = mcnemar(a, b, hit=lambda o: o == "success")
        rows.append({"model_sha256": key[0], "world": key[1], "stream": key[2], "first_case": key[3],
                     "stall_window": key[4][0], "goal_tiebreak": key[4][1], "n": key[5],
                     "cases": len(a), "success_before": sum(o == "success" for o in a) / len(a),
                     "success_after": sum(o == "success" for o in b) / len(b),
                     "same_outcome": sum(x == y for x, y in zip(a, b)), **test})
    return rows


def markdown(rows: list[dict], before: str, after: str) -> str:
    """The paired rows as a Markdown table."""
    if not rows:
        return (f"No table of {before} pairs with one of {after} (same model, world, stream, first case, guards "
                "and N).\n")
    fell = sum(r["significant"] and r["success_after"] < r["success_before"] for r in rows)
    lines = [f"Paired: {before} (before) against {after} (after), success per case, McNemar 5 %.", "",
             "| model | world | N | cases | success before | after | same outcome | discordant (lost / won) | p |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {str(r['model_sha256'])[:8]}… | {r['world']} | {r['n']} | {r['cases']} | "
                     f"{r['success_before']:.3f} | {r['success_after']:.3f} | {r['same_outcome']} | "
                     f"{r['discordant']} ({r['b10']} / {r['b01']}) | {r['p']:.3g}"
                     f"{' *' if r['significant'] else ''} |")
    lines += ["", f"{len(rows)} tables paired; {fell} with a significant fall in success."]
    return "\n".join(lines) + "\n"
