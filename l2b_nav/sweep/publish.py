"""What leaves a sweep folder: its tables for docs/ (``--export``) and the bundled models (``--bundle``); and
what comes back (``--restore``: the runs whose weights were bundled, from the export).

None needs Ray: they read the folder a sweep wrote (``sweep.json`` and the run folders) or its export.

**The bundling rule** (one per beta, written before any model was chosen): among the finished runs
of L2B-SARL at that beta, the one with the highest *training validation score*, i.e.
``model.json["validation"]["score"]``. That is the score (``eval.metrics.selection_score``) each run chose
its own checkpoint with, on validation cases 0..val_cases-1 per N spread over the recipe's training
worlds (``env_mix``: a beep that always works, half of the pedestrians deaf, nobody reacting,
the push through ORCA). Ties go to the lower seed. Test cases play no part. The same rule picks the
SARL run that ``--bundle-sarl`` installs.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from ..provenance import file_sha256, files_by_sha256
from .grid import INDEX, RUN_FILE, read_json

#: per-run files copied by --export: the spec and sessions, the metadata (config, commit, wall time, the
#: tables of training), the evaluations and the learning curve; never the weights
EXPORTED = (RUN_FILE, "model.json", "val.json", "test.json", "robustness.json", "log.csv")
RULE = ("highest training validation score (model.json validation.score: the selection score each run chose "
        "its checkpoint with, validation cases over the training worlds); ties to the lower seed")


def _index(sweep_dir: Path) -> dict:
    index = read_json(sweep_dir / INDEX)
    if index is None:
        raise ValueError(f"{sweep_dir / INDEX} does not exist: give the --out folder of a sweep")
    return index


def export(sweep_dir: Path, dest: Path) -> list[Path]:
    """Copy ``sweep.json`` and each run's :data:`EXPORTED` files (no weights) to ``dest``; the index keeps
    every model's sha256, so each table there still names the file it measured."""
    index = _index(sweep_dir)
    if dest.resolve() == sweep_dir.resolve():
        raise ValueError(f"--export {dest} is the sweep folder itself: give another folder (e.g. docs/sweep)")
    dest.mkdir(parents=True, exist_ok=True)
    written = [path for run in index["runs"] for path in _copy_tables(sweep_dir / run["dir"], dest / run["dir"])]
    shutil.copyfile(sweep_dir / INDEX, dest / INDEX)
    return written + [dest / INDEX]


def _copy_tables(src: Path, dest: Path) -> list[Path]:
    """Copy the :data:`EXPORTED` files a run folder has (never its weights); the copies."""
    written = []
    for name in EXPORTED:
        if (src / name).is_file():
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / name, dest / name)
            written.append(dest / name)
    return written


def _copy_checked(src: Path, dest: Path, sha: str) -> None:
    """Copy model weights, then check that the copy has the sha256 the tables name."""
    shutil.copyfile(src, dest)
    if file_sha256(dest) != sha:
        raise RuntimeError(f"{dest}: the copy's sha256 differs from {src}")


def restore(export_dir: Path, sweep_dir: Path, models_dir: Path) -> dict:
    """Rebuild the runs of an exported sweep whose weights were bundled: each run of ``export_dir``'s index whose
    ``model_sha256`` is the sha256 of a file in ``models_dir`` gets its exported tables back and that file as
    ``model.pt`` (sha256 checked), so a sweep with the same grid skips it. A folder does not survive from one
    session to the next (``runs/`` is ignored); the runs without bundled weights are left to train again, and a
    run that already has ``model.pt`` is left as it is. ``sweep.json`` is copied when ``sweep_dir`` has none,
    so the earlier sessions' wall times stay in the index."""
    index = _index(export_dir)
    if sweep_dir.resolve() == export_dir.resolve():
        raise ValueError(f"--restore {export_dir} is the sweep folder itself: give another --out "
                         "(e.g. runs/sweep_fast)")
    by_sha = files_by_sha256(models_dir)
    out: dict[str, list[str]] = {"restored": [], "present": [], "no_weights": []}
    for run in index["runs"]:
        run_dir, sha = sweep_dir / run["dir"], run.get("model_sha256")
        if (run_dir / "model.pt").is_file():
            out["present"].append(run["dir"])
            continue
        if sha not in by_sha:
            out["no_weights"].append(run["dir"])
            continue
        run_dir.mkdir(parents=True, exist_ok=True)
        _copy_tables(export_dir / run["dir"], run_dir)
        _copy_checked(by_sha[sha], run_dir / "model.pt", sha)
        out["restored"].append(run["dir"])
    if not (sweep_dir / INDEX).is_file():
        sweep_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(export_dir / INDEX, sweep_dir / INDEX)
    return out


#: where ``--bundle-sarl`` installs the sweep's SARL run (``sarl.pt``, the SARL of the robustness bar, stays)
SARL_SWEEP_NAME = "sarl_sweep.pt"


def candidates(sweep_dir: Path, beta: float | None, policy: str = "l2b_sarl") -> list[dict]:
    """Finished runs of ``policy`` at ``beta`` (None for SARL), each with its training validation score,
    best first."""
    out = []
    for run in _index(sweep_dir)["runs"]:
        if run["policy"] != policy:
            continue
        if beta is not None and (run["beta"] is None or abs(run["beta"] - beta) > 1e-9):
            continue
        meta = read_json(sweep_dir / run["dir"] / "model.json")
        if run.get("state") != "done" or meta is None or not (sweep_dir / run["dir"] / "model.pt").is_file():
            continue
        score = (meta.get("validation") or {}).get("score")
        if score is not None:
            out.append({"run": run["dir"], "seed": run["seed"], "score": float(score),
                        "model_sha256": file_sha256(sweep_dir / run["dir"] / "model.pt")})
    return sorted(out, key=lambda c: (-c["score"], c["seed"]))


def bundle(sweep_dir: Path, betas: list[float], models_dir: Path, record: Path | None = None) -> dict:
    """Install each beta's chosen run as ``models_dir/l2b_sarl_beta<beta>.pt`` (+ .json) by :data:`RULE`;
    returns (and writes to ``record``) the candidates and the choice per beta."""
    from ..learn.planner import bundled_model_path

    chosen = {}
    for beta in betas:
        ranked = candidates(sweep_dir, beta)
        if not ranked:
            raise ValueError(f"--bundle {beta:g}: no finished L2B-SARL run at beta {beta:g} in {sweep_dir}")
        chosen[f"{beta:g}"] = {"chosen": ranked[0], "candidates": ranked}
    for beta in betas:
        _install(sweep_dir, chosen[f"{beta:g}"]["chosen"], models_dir / bundled_model_path("l2b_sarl", beta).name)
    out = {"rule": RULE, "sweep": str(sweep_dir), "betas": chosen}
    _record(record, sweep_dir, "betas", chosen)
    return out


def bundle_sarl(sweep_dir: Path, models_dir: Path, record: Path | None = None) -> dict:
    """Install the sweep's SARL run chosen by :data:`RULE` as ``models_dir/`` :data:`SARL_SWEEP_NAME` (+ .json),
    so that the report's figures find it by sha256 where the sweep's folder is not (a clean clone)."""
    ranked = candidates(sweep_dir, None, "sarl")
    if not ranked:
        raise ValueError(f"--bundle-sarl: no finished SARL run in {sweep_dir}")
    _install(sweep_dir, ranked[0], models_dir / SARL_SWEEP_NAME)
    chosen = {"chosen": ranked[0], "candidates": ranked, "installed_as": SARL_SWEEP_NAME}
    _record(record, sweep_dir, "sarl", chosen)
    return {"rule": RULE, "sweep": str(sweep_dir), "sarl": chosen}


def _install(sweep_dir: Path, run: dict, target: Path) -> None:
    """Copy a candidate's ``model.pt`` and ``model.json`` to ``target`` (+ .json), checking the copy's sha256."""
    _copy_checked(sweep_dir / run["run"] / "model.pt", target, run["model_sha256"])
    shutil.copyfile(sweep_dir / run["run"] / "model.json", target.with_suffix(".json"))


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
