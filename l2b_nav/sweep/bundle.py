"""What leaves a sweep folder: its tables for docs/ (``--export``) and the bundled models (``--bundle``); and
what comes in (``--restore``: the exported runs, from the export; ``--adopt``: a run trained by hand).

An export keeps one set of weights per policy and beta: that of the run the bundling rule chooses today (unless
a file of ``l2b_nav/models`` has its sha256 at export time), so a sweep spread over sessions whose ``runs/``
folder is lost can still bundle its choice at the end. ``--restore`` gives every finished run its weights where
the export or ``l2b_nav/models`` has them; the rest come back *archived* (tables and sha256, no weights) and
count as done. Bundle before exporting: a bundled choice is then not copied twice.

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

import dataclasses
import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

from ..provenance import file_sha256, files_by_sha256
from .grid import ARCHIVE, INDEX, RUN_FILE, RunSpec, archived_sha, model_sha, read_json, trained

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


def export(sweep_dir: Path, dest: Path, models_dir: Path) -> list[Path]:
    """Copy ``sweep.json`` and each run's :data:`EXPORTED` files to ``dest``; the index keeps every model's
    sha256, so each table there still names the file it measured. Weights only of :func:`choices` not bundled
    in ``models_dir`` (an earlier export's weights of a run no longer chosen are removed)."""
    index = _index(sweep_dir)
    if dest.resolve() == sweep_dir.resolve():
        raise ValueError(f"--export {dest} is the sweep folder itself: give another folder (e.g. docs/sweep)")
    dest.mkdir(parents=True, exist_ok=True)
    written = [path for run in index["runs"] for path in _copy_tables(sweep_dir / run["dir"], dest / run["dir"])]
    bundled = files_by_sha256(models_dir)
    keep = {c["run"]: c for c in choices(sweep_dir) if c["model_sha256"] not in bundled}
    for run in index["runs"]:
        target, src = dest / run["dir"] / "model.pt", sweep_dir / run["dir"] / "model.pt"
        if run["dir"] not in keep:
            target.unlink(missing_ok=True)  # not chosen (any more), or bundled: no copy here
        elif src.is_file():
            _copy_checked(src, target, keep[run["dir"]]["model_sha256"])
            written.append(target)
        elif not (target.is_file() and file_sha256(target) == keep[run["dir"]]["model_sha256"]):
            print(f"warning: the rule chooses {run['dir']}, but neither {sweep_dir} nor {dest} has its weights: "
                  "it cannot be bundled from this export", file=sys.stderr)
    shutil.copyfile(sweep_dir / INDEX, dest / INDEX)
    return written + [dest / INDEX]


def choices(sweep_dir: Path) -> list[dict]:
    """What :data:`RULE` chooses today: one run per policy and beta (SARL: one), as :func:`candidates` gives it."""
    groups = {(r["policy"], None if r["policy"] == "sarl" else r["beta"]) for r in _index(sweep_dir)["runs"]}
    ranked = (candidates(sweep_dir, beta, policy) for policy, beta in sorted(groups, key=str))
    return [c[0] for c in ranked if c]


def _copy_tables(src: Path, dest: Path) -> list[Path]:
    """Copy the :data:`EXPORTED` files a run folder has (never its weights), removing those of an earlier copy
    that the run no longer has; the copies."""
    written = []
    for name in EXPORTED:
        if (src / name).is_file():
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / name, dest / name)
            written.append(dest / name)
        else:
            (dest / name).unlink(missing_ok=True)
    return written


def _copy_checked(src: Path, dest: Path, sha: str) -> None:
    """Copy model weights to ``dest`` only if the copy has the sha256 the tables name (checked on a temporary
    file, so a failed check leaves nothing behind)."""
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.copyfile(src, tmp)
    if file_sha256(tmp) != sha:
        tmp.unlink()
        raise RuntimeError(f"{src}: its sha256 is not {sha[:12]}..., the one the tables name; nothing copied")
    tmp.replace(dest)


def restore(export_dir: Path, sweep_dir: Path, models_dir: Path) -> dict:
    """Rebuild the finished runs of an exported sweep in ``sweep_dir``, so a sweep with the same grid skips them
    (``runs/`` is ignored: a folder does not survive from one session to the next). Each gets its exported tables
    back and, where a file of ``models_dir`` or the export has its ``model_sha256``, that file as ``model.pt``
    (sha256 checked: "restored"); the others come back archived (:data:`grid.ARCHIVE`: done, never evaluated
    again). An archived run gets its weights when they can be found now ("restored"); other runs already there
    (trained, or archived without weights to be found) are left as they are ("present"); unfinished exported runs
    are left to train ("to_train"). ``sweep.json`` is copied when ``sweep_dir`` has none, so the earlier
    sessions' wall times stay in the index."""
    index = _index(export_dir)
    if sweep_dir.resolve() == export_dir.resolve():
        raise ValueError(f"--restore {export_dir} is the sweep folder itself: give another --out "
                         "(e.g. runs/sweep_fast)")
    by_sha = files_by_sha256(models_dir)
    out: dict[str, list[str]] = {"restored": [], "archived": [], "present": [], "to_train": []}
    for run in index["runs"]:
        run_dir, sha, src = sweep_dir / run["dir"], run.get("model_sha256"), export_dir / run["dir"]
        weights = by_sha.get(sha) or ((src / "model.pt") if (src / "model.pt").is_file() else None)
        archived = archived_sha(run_dir)
        if trained(run_dir) or (archived and (archived != sha or weights is None)):
            out["present"].append(run["dir"])
            continue
        if archived:  # archived in an earlier restore; its weights are found now
            _copy_checked(weights, run_dir / "model.pt", sha)
            (run_dir / ARCHIVE).unlink()
            out["restored"].append(run["dir"])
            continue
        if run.get("state") != "done" or not sha or not (src / "model.json").is_file():
            out["to_train"].append(run["dir"])
            continue
        run_dir.mkdir(parents=True, exist_ok=True)
        _copy_tables(src, run_dir)
        if weights is not None:
            _copy_checked(weights, run_dir / "model.pt", sha)
            out["restored"].append(run["dir"])
        else:
            (run_dir / ARCHIVE).write_text(json.dumps({"model_sha256": sha, "restored_from": str(export_dir)},
                                                      indent=2) + "\n")
            out["archived"].append(run["dir"])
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
        run_dir = sweep_dir / run["dir"]
        meta = read_json(run_dir / "model.json")
        sha = model_sha(run_dir)  # its model.pt's, or an archived run's record
        if run.get("state") != "done" or meta is None or sha is None:
            continue
        score = (meta.get("validation") or {}).get("score")
        if score is not None:
            out.append({"run": run["dir"], "seed": run["seed"], "score": float(score), "model_sha256": sha})
    return sorted(out, key=lambda c: (-c["score"], c["seed"]))


def bundle(sweep_dir: Path, betas: list[float], models_dir: Path, record: Path | None = None,
           keep: str | None = None) -> dict:
    """Install each beta's chosen run as ``models_dir/l2b_sarl_beta<beta>.pt`` (+ .json) by :data:`RULE`;
    returns (and writes to ``record``) the candidates and the choice per beta. ``keep``: a bundled file with
    other weights is first renamed ``l2b_sarl_beta<beta>_<keep>.pt`` (+ .json) instead of overwritten."""
    from ..learn.planner import bundled_model_path

    chosen = {}
    for beta in betas:
        ranked = candidates(sweep_dir, beta)
        if not ranked:
            raise ValueError(f"--bundle {beta:g}: no finished L2B-SARL run at beta {beta:g} in {sweep_dir}")
        chosen[f"{beta:g}"] = {"chosen": ranked[0], "candidates": ranked}
    targets = {b: models_dir / bundled_model_path("l2b_sarl", float(b)).name for b in chosen}
    # every choice installable before any is installed
    old = {b: _prepare(sweep_dir, c["chosen"], targets[b], keep) for b, c in chosen.items()}
    for b, c in chosen.items():
        c["replaced"] = _install(sweep_dir, c["chosen"], targets[b], old[b], keep)
    out = {"rule": RULE, "sweep": str(sweep_dir), "betas": chosen}
    _record(record, sweep_dir, "betas", chosen)
    return out


def bundle_sarl(sweep_dir: Path, models_dir: Path, record: Path | None = None, keep: str | None = None) -> dict:
    """Install the sweep's SARL run chosen by :data:`RULE` as ``models_dir/`` :data:`SARL_SWEEP_NAME` (+ .json),
    so that the report's figures find it by sha256 where the sweep's folder is not (a clean clone); ``keep``
    as in :func:`bundle`."""
    ranked = candidates(sweep_dir, None, "sarl")
    if not ranked:
        raise ValueError(f"--bundle-sarl: no finished SARL run in {sweep_dir}")
    target = models_dir / SARL_SWEEP_NAME
    old = _prepare(sweep_dir, ranked[0], target, keep)
    replaced = _install(sweep_dir, ranked[0], target, old, keep)
    chosen = {"chosen": ranked[0], "candidates": ranked, "installed_as": SARL_SWEEP_NAME, "replaced": replaced}
    _record(record, sweep_dir, "sarl", chosen)
    return {"rule": RULE, "sweep": str(sweep_dir), "sarl": chosen}


def _prepare(sweep_dir: Path, run: dict, target: Path, keep: str | None) -> str | None:
    """Check that ``run`` can be installed as ``target``: its weights are in the sweep folder and, with ``keep``,
    the renamed copy of ``target`` would not overwrite other weights. Returns the sha256 of ``target`` when it
    holds other weights than ``run``'s (None: no file, or the same weights)."""
    if not (sweep_dir / run["run"] / "model.pt").is_file():
        raise ValueError(f"the rule chooses {run['run']}, whose weights this sweep folder does not have (restored "
                         "archived: its export did not keep them): train it again (delete "
                         f"{sweep_dir / run['run']} and run the sweep) before bundling; nothing was installed")
    old = file_sha256(target) if target.is_file() else None
    if old == run["model_sha256"]:
        return None
    kept = None if old is None or keep is None else kept_path(target, keep)
    if kept is not None and kept.is_file() and file_sha256(kept) != old:
        raise ValueError(f"--bundle-keep {keep}: {kept} holds other weights than {target}; choose another suffix; "
                         "nothing was installed")
    return old


def check_keep_suffix(keep: str | None) -> None:
    """``--bundle-keep`` is a file-name part: letters, digits, ``_``, ``-`` and ``.``."""
    if keep is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", keep):
        raise ValueError(f"--bundle-keep {keep!r} is invalid: expected a file-name part such as pooled or fastval")


def kept_path(target: Path, keep: str) -> Path:
    return target.with_name(f"{target.stem}_{keep}{target.suffix}")


def _install(sweep_dir: Path, run: dict, target: Path, old: str | None, keep: str | None = None) -> dict | None:
    """Copy a candidate's ``model.pt`` and ``model.json`` to ``target`` (+ .json), checking the copy's sha256.
    ``old``: what :func:`_prepare` found at ``target``. Returns what ``target`` held before when it had other
    weights: its sha256 and, with ``keep``, where it went."""
    replaced = None if old is None else {"model_sha256": old, "kept_as": None}
    if replaced is not None and keep is not None:
        kept = kept_path(target, keep)
        shutil.copyfile(target, kept)
        if target.with_suffix(".json").is_file():
            shutil.copyfile(target.with_suffix(".json"), kept.with_suffix(".json"))
        replaced["kept_as"] = kept.name
    elif replaced is not None:
        print(f"warning: {target.name} (sha256 {old[:12]}...) is replaced and not kept; "
              "give --bundle-keep SUFFIX to keep it", file=sys.stderr)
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


#: the keys a run adopted into a sweep may differ in from the grid point's config, where the point leaves them
#: ``auto``: the precision, which ``auto`` resolves per CPU (``train.native_bf16``), so one recipe trains in fp32
#: or bf16
ADOPT_MAY_DIFFER = ("bf16_acting", "bf16_learning")


def _auto_keys(spec: RunSpec) -> set[str]:
    """The :data:`ADOPT_MAY_DIFFER` keys that ``spec`` leaves to ``auto`` (its YAML and overrides)."""
    import yaml

    from ..learn.train import DEFAULT_CONFIG

    data = yaml.safe_load(Path(spec.config or DEFAULT_CONFIG).read_text()) or {}
    given = {**data, **spec.overrides()}
    return {k for k in ADOPT_MAY_DIFFER if given.get(k, "auto") == "auto"}


def adopt(src: Path, specs: list[RunSpec], sweep_dir: Path) -> RunSpec:
    """Take a finished ``train --out SRC`` run made outside the sweep in as the grid point whose config it has
    (every key equal to what the point's ``train`` would run with, but :data:`ADOPT_MAY_DIFFER` that it leaves
    ``auto``): its weights
    (sha256 checked), metadata and learning curve are copied, ``sweep_run.json`` records where they came from, and
    the sweep then evaluates it as any trained point. Returns the point."""
    from ..learn.train import BEFORE_KEYS, new_run_config

    missing = [n for n in ("model.pt", "model.json", "config.json") if not (src / n).is_file()]
    if missing:
        raise ValueError(f"--adopt {src}: no {', '.join(missing)} there: give the --out folder of a finished "
                         "`python -m l2b_nav train`")
    got = {**BEFORE_KEYS, **json.loads((src / "config.json").read_text())}
    differences = {}
    for spec in specs:
        want = dataclasses.asdict(new_run_config(spec.config, spec.overrides(), policy=spec.policy,
                                                 beta=spec.beta, seed=spec.seed))
        free = _auto_keys(spec)
        differences[spec.name] = sorted(k for k in set(want) | set(got) if k not in free and want.get(k) != got.get(k))
    matching = [spec for spec in specs if not differences[spec.name]]
    if not matching:
        name = min(differences, key=lambda n: len(differences[n]))
        raise ValueError(f"--adopt {src}: its config is no grid point's (nearest {name}, differing in "
                         f"{differences[name]}): adopt only a run of this sweep's recipe")
    spec, run_dir = matching[0], sweep_dir / matching[0].name
    if (run_dir / "config.json").is_file() or (run_dir / "model.json").is_file():
        raise ValueError(f"--adopt {src}: grid point {spec.name} already has a run in {run_dir}")
    run_dir.mkdir(parents=True, exist_ok=True)
    _copy_checked(src / "model.pt", run_dir / "model.pt", file_sha256(src / "model.pt"))
    for name in ("model.json", "config.json", "log.csv"):
        if (src / name).is_file():
            shutil.copyfile(src / name, run_dir / name)
    meta = json.loads((src / "model.json").read_text())
    session = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "host": os.uname().nodename,
               "state_before": "new", "status": "adopted", "adopted_from": str(src.resolve()),
               "adopted_train_wall_time_s": meta.get("wall_time_s"), "commit": meta.get("commit"),
               "stages_s": {}, "stages_cpu_s": {}, "wall_time_s": 0.0}
    earlier = (read_json(run_dir / RUN_FILE) or {}).get("sessions", [])  # e.g. a training cut off before config.json
    record = {"spec": spec.to_dict(), "sessions": earlier + [session]}
    (run_dir / RUN_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return spec
