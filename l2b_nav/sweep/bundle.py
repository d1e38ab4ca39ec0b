"""``sweep --bundle`` / ``--bundle-sarl``: install a sweep's chosen runs as the bundled models of
``l2b_nav/models``. No Ray: it reads the folder a sweep wrote (``sweep.json`` and the run folders).

**The bundling rule** (one per beta, written before any model was chosen): among the finished runs
of L2B-SARL at that beta, the one with the highest *training validation score*, i.e.
``model.json["validation"]["score"]``. That is the score (``selection_score`` of the metrics) each run chose
its own checkpoint with, on validation cases 0..val_cases-1 per N spread over the recipe's training
worlds (``env_mix``: a beep that always works, half of the pedestrians deaf, nobody reacting,
the push through ORCA). Ties go to the lower seed. Test cases play no part. The same rule picks the
SARL run that ``--bundle-sarl`` installs.
"""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from ..provenance import file_sha256
from .grid import INDEX, model_sha, read_json

RULE = ("highest training validation score (model.json validation.score: the selection score each run chose "
        "its checkpoint with, validation cases over the training worlds); ties to the lower seed")
#: where ``--bundle-sarl`` installs the sweep's SARL run (``sarl.pt``, the SARL of the robustness bar, stays)
SARL_SWEEP_NAME = "sarl_sweep.pt"


def _index(sweep_dir: Path) -> dict:
    index = read_json(sweep_dir / INDEX)
    if index is None:
        raise ValueError(f"{sweep_dir / INDEX} does not exist: give the --out folder of a sweep")
    return index


def candidates(sweep_dir: Path, beta: float | None, policy: str = "l2b_sarl") -> list[dict]:
    """Finished runs of ``policy`` at ``beta`` (None for SARL) with their weights, each with its training
    validation score, best first."""
    out = []
    for run in _index(sweep_dir)["runs"]:
        if run["policy"] != policy:
            continue
        if beta is not None and (run["beta"] is None or abs(run["beta"] - beta) > 1e-9):
            continue
        run_dir = sweep_dir / run["dir"]
        meta = read_json(run_dir / "model.json")
        sha = model_sha(run_dir)
        if run.get("state") != "done" or meta is None or sha is None:
            continue
        score = (meta.get("validation") or {}).get("score")
        if score is not None:
            out.append({"run": run["dir"], "seed": run["seed"], "score": float(score), "model_sha256": sha})
    return sorted(out, key=lambda c: (-c["score"], c["seed"]))


def bundle(sweep_dir: Path, betas: list[float], models_dir: Path, record: Path | None = None) -> dict:
    """Install each beta's chosen run as ``models_dir/l2b_sarl_beta<beta>.pt`` (+ .json) by :data:`RULE`;
    returns (and writes to ``record``) the candidates and the choice per beta. Every beta must have a choice
    before any is installed."""
    from ..learn.planner import bundled_model_path

    chosen = {}
    for beta in betas:
        ranked = candidates(sweep_dir, beta)
        if not ranked:
            raise ValueError(f"--bundle {beta:g}: no finished L2B-SARL run at beta {beta:g} in {sweep_dir}")
        chosen[f"{beta:g}"] = {"chosen": ranked[0], "candidates": ranked}
    for b, c in chosen.items():
        c["replaced"] = _install(sweep_dir, c["chosen"], models_dir / bundled_model_path("l2b_sarl", float(b)).name)
    _record(record, sweep_dir, "betas", chosen)
    return {"rule": RULE, "sweep": str(sweep_dir), "betas": chosen}


def bundle_sarl(sweep_dir: Path, models_dir: Path, record: Path | None = None) -> dict:
    """Install the sweep's SARL run chosen by :data:`RULE` as ``models_dir/`` :data:`SARL_SWEEP_NAME` (+ .json),
    so that the report's figures find it by sha256 where the sweep's folder is not (a clean clone)."""
    ranked = candidates(sweep_dir, None, "sarl")
    if not ranked:
        raise ValueError(f"--bundle-sarl: no finished SARL run in {sweep_dir}")
    replaced = _install(sweep_dir, ranked[0], models_dir / SARL_SWEEP_NAME)
    chosen = {"chosen": ranked[0], "candidates": ranked, "installed_as": SARL_SWEEP_NAME, "replaced": replaced}
    _record(record, sweep_dir, "sarl", chosen)
    return {"rule": RULE, "sweep": str(sweep_dir), "sarl": chosen}


def _copy_checked(src: Path, dest: Path, sha: str) -> None:
    """Copy model weights to ``dest`` only if the copy has the sha256 the tables name (checked on a temporary
    file, so a failed check leaves nothing behind)."""
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.copyfile(src, tmp)
    if file_sha256(tmp) != sha:
        tmp.unlink()
        raise RuntimeError(f"{src}: its sha256 is not {sha[:12]}..., the one the tables name; nothing copied")
    tmp.replace(dest)


def _install(sweep_dir: Path, run: dict, target: Path) -> dict | None:
    """Copy a candidate's ``model.pt`` and ``model.json`` to ``target`` (+ .json), checking the copy's sha256.
    Returns ``{"model_sha256": ...}`` of what ``target`` held before when it had other weights (warned: the
    evaluations naming that sha256 then name a file that git history keeps), else None."""
    old = file_sha256(target) if target.is_file() else None
    replaced = None if old is None or old == run["model_sha256"] else {"model_sha256": old}
    if replaced is not None:
        print(f"warning: {target.name} (sha256 {old[:12]}...) is replaced by the weights of {run['run']}",
              file=sys.stderr)
    _copy_checked(sweep_dir / run["run"] / "model.pt", target, run["model_sha256"])
    shutil.copyfile(sweep_dir / run["run"] / "model.json", target.with_suffix(".json"))
    return replaced


def _record(record: Path | None, sweep_dir: Path, key: str, chosen: dict) -> None:
    """Merge a choice into ``record[key]`` of the ``--bundle-record`` JSON (other betas / SARL keep theirs)."""
    if record is None:
        return
    old = read_json(record) or {}
    old.setdefault("rule", RULE)
    old.setdefault(key, {}).update(chosen)
    old["sweep"] = str(sweep_dir)
    record.parent.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps(old, indent=2) + "\n")
