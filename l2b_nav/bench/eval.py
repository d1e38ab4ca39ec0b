"""``python -m l2b_nav bench eval``: wall time of the exact evaluation every table uses.

Each run is one ``eval`` of the bundled L2B-SARL beta = 0.2 as the policy node deploys it (guards on, crowd cost
on), 500 test cases per N = 5, 10, 15, 20 (``--quick``: 10) on all cores, in a fresh process. With
``--baseline TREE`` the same command of that source tree (e.g. a git worktree of an older commit) runs too, the
two alternating (A B A B ...), so that their ratio is measured in one run; both must give the same table. Each
run of today's tree is followed by the same ``eval`` in the policy node's robot loop (``--loop robot --latency
0.1``, ``eval.robot_loop``): its wall time against lockstep's (target: at most 3x) and its table.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .sim import TREE_FIRST, check_tree, tree_commit

DENSITIES = ("5", "10", "15", "20")
#: the eval of the tree of argv[1]; the rest of argv is eval's command line
RUN_TREE = TREE_FIRST + """
from l2b_nav.__main__ import main
sys.exit(main(sys.argv[2:]))
"""
#: flags every tree since issue 36's reference understands: the deployed guards spelt out
FLAGS = ["eval", "--policy", "l2b_sarl", "--beta", "0.2", "--stall-window", "2", "--goal-tiebreak", "0.01"]
ROBOT_LOOP = ["--loop", "robot", "--latency", "0.1"]  # today's tree only (the loop came with issue 39)
LOOP_TARGET = 3.0  # the robot loop's wall time over lockstep's, at most


def run_eval(tree: Path, cases: int, out: Path, extra: tuple = ()) -> dict:
    """One ``eval`` of ``tree`` in a new process (with the ``extra`` flags): its wall time and its table."""
    cmd = [sys.executable, "-c", RUN_TREE, str(tree), *FLAGS, *extra, "--cases", str(cases), "--json", str(out)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tree)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"eval of {tree} failed ({done.returncode}): {done.stderr.strip()[-400:]}")
    table = json.loads(out.read_text())
    return {"wall_s": wall, "table": {n: {k: table[n][k] for k in ("success", "collision", "timeout", "time")}
                                      for n in DENSITIES}}


def run(repeats: int = 3, quick: bool = False, baseline: Path | None = None) -> dict:
    """Median wall time of ``repeats`` evals (and of ``baseline``'s, alternating); prints it and the ratio."""
    if repeats < 1:
        raise ValueError(f"repeats={repeats} is invalid: expected an integer >= 1")
    cases = 10 if quick else 500
    today = Path(__file__).resolve().parents[2]
    trees = [today] + ([check_tree(baseline)] if baseline is not None else [])
    runs: dict[Path, list[dict]] = {t: [] for t in trees}
    loop_runs: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for i, tree in enumerate(trees):
                runs[tree].append(run_eval(tree, cases, Path(tmp) / f"{i}_{r}.json"))
                if i == 0:
                    loop_runs.append(run_eval(tree, cases, Path(tmp) / f"loop_{r}.json", tuple(ROBOT_LOOP)))
    walls = {t: statistics.median(x["wall_s"] for x in rs) for t, rs in runs.items()}
    episodes = cases * len(DENSITIES)
    print(f"eval of the bundled beta = 0.2, deployed guards, {episodes} episodes, {os.cpu_count()} cores, "
          f"median of {repeats} runs")
    print(f"today    {walls[today]:7.1f} s  (commit {tree_commit(today)})")
    result = {"episodes": episodes, "repeats": repeats, "quick": quick, "cpus": os.cpu_count(),
              "commit": tree_commit(today), "wall_s": round(walls[today], 2),
              "runs_s": [round(x["wall_s"], 2) for x in runs[today]], "table": runs[today][0]["table"]}
    loop_wall = statistics.median(x["wall_s"] for x in loop_runs)
    loop_ratio = loop_wall / walls[today]
    print(f"robot loop {loop_wall:5.1f} s  ({' '.join(ROBOT_LOOP)}): {loop_ratio:.2f}x lockstep's "
          f"(target <= {LOOP_TARGET:g}x)")
    result["robot_loop"] = {"flags": ROBOT_LOOP, "wall_s": round(loop_wall, 2),
                            "runs_s": [round(x["wall_s"], 2) for x in loop_runs], "ratio": round(loop_ratio, 3),
                            "target": LOOP_TARGET, "table": loop_runs[0]["table"]}
    if baseline is not None:
        base = trees[1]
        same = all(x["table"] == runs[today][0]["table"] for rs in runs.values() for x in rs)
        ratio = walls[base] / walls[today]
        print(f"baseline {walls[base]:7.1f} s  (commit {tree_commit(base)}, {base})")
        print(f"today is {ratio:.2f}x as fast; the tables are {'the same' if same else 'DIFFERENT'}")
        result["baseline"] = {"tree": str(base), "commit": tree_commit(base), "wall_s": round(walls[base], 2),
                              "runs_s": [round(x["wall_s"], 2) for x in runs[base]], "speedup": round(ratio, 3),
                              "same_table": same}
    return result
