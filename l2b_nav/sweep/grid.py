"""The sweep grid and the pipeline of one grid point; no Ray here (``cli`` distributes the points).

A grid point is one training run in ``SWEEP_DIR/<name>/``: ``python -m l2b_nav train`` (with
``--resume`` when an earlier session left its ``config.json``), then ``python -m l2b_nav eval`` of
its ``model.pt`` on the validation stream (``val.json``) and the test stream (``test.json``), and
optionally ``python -m l2b_nav robustness`` (``robustness.json``). Every stage is a subprocess of
the project's own command line, so a sweep trains and evaluates exactly as a user would by hand.
What a point has already done is read from its folder: finished stages are never run twice.
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import dataclasses
import functools
import io
import itertools
import json
import os
import re
import resource
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import PACKAGE_DIR
from ..provenance import file_sha256
from ..sim.metrics import density_rows

INDEX = "sweep.json"  # the sweep's index, in SWEEP_DIR
RUN_FILE = "sweep_run.json"  # a grid point's spec and the sweep sessions that worked on it
REPO_ROOT = PACKAGE_DIR.parent
AXES = ("policy", "beta", "seed")  # the grid's own axes: not allowed as --set / --factor keys


@dataclass
class RunSpec:
    """One grid point: what ``train`` gets besides ``--out``."""

    policy: str
    beta: float | None  # None for sarl (it never beeps, so Eq. 7's beta plays no part)
    seed: int
    factors: dict = field(default_factory=dict)  # this point's --factor levels
    fixed: dict = field(default_factory=dict)  # --set overrides shared by every point
    config: str | None = None  # training YAML (None: train's default config/train.yaml)

    @property
    def name(self) -> str:
        name = self.policy + (f"_b{self.beta:g}" if self.beta is not None else "") + f"_s{self.seed}"
        for key, value in sorted(self.factors.items()):
            name += f"__{key}={_short(value)}"
        return name

    def overrides(self) -> dict:
        return {**self.fixed, **self.factors}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class EvalPlan:
    """The evaluations every grid point gets after training."""

    humans: list = field(default_factory=lambda: [5, 10, 15, 20])
    val_cases: int = 500
    val_first_case: int = 2000  # val cases 0..val_cases-1 of training select the checkpoint: keep away
    test_cases: int = 500
    test_first_case: int = 0
    robustness: bool = False
    robustness_args: list = field(default_factory=list)
    workers: int = 1  # eval processes of one point (= cores it holds)

    def stages(self) -> dict[str, dict]:
        """stage name -> what its JSON must hold (stream, first case, cases per N; a grid's worlds too)."""
        out = {"val": {"stream": "val", "first_case": self.val_first_case, "cases": self.val_cases},
               "test": {"stream": "test", "first_case": self.test_first_case, "cases": self.test_cases}}
        if self.robustness:
            out["robustness"] = robustness_plan(self.robustness_args)
        return out


def robustness_plan(args: list[str]) -> dict:
    """What ``robustness ARGS`` writes: stream, first case, cases per N, densities, worlds with their
    environment changes, and the decision knobs ARGS sets (a folder whose grid was made with other
    arguments is measured again, not taken as done). Parsed once per argument list: a sweep's index
    asks for it for every stage of every run after each finished run. Read-only."""
    return _robustness_plan(tuple(args))


@functools.cache
def _robustness_plan(args: tuple[str, ...]) -> dict:
    from ..eval.cli import _parse_env_set
    from ..eval.robustness import WORLDS, add_arguments, resolve_worlds  # argparse and JSON only: no torch

    parser = argparse.ArgumentParser(prog="robustness", add_help=False)
    add_arguments(parser)
    bad = f"--robustness-args {' '.join(args)!r} is invalid"
    said = io.StringIO()
    try:
        with contextlib.redirect_stderr(said):  # argparse's usage text would name another command line
            ns = parser.parse_args(["--policy", "sarl", *args])
        worlds = resolve_worlds(ns.worlds)
        extra = _parse_env_set(ns.env_set)
    except SystemExit:
        why = (said.getvalue().strip().splitlines() or ["?"])[-1].replace("robustness: error: ", "")
        raise ValueError(f"{bad}: {why} (see python -m l2b_nav robustness --help)") from None
    except ValueError as exc:
        raise ValueError(f"{bad}: {exc}") from None
    # the decision knobs the verb takes and records at the top of its JSON (those it has: getattr)
    knobs = {k: getattr(ns, k) for k in ("compliance_prior", "response_pooling") if getattr(ns, k, None) is not None}
    if getattr(ns, "response_tracking", None) is not None:
        knobs["response_tracking"] = ns.response_tracking == "on"
    return {"stream": ns.stream, "first_case": ns.first_case, "cases": ns.cases, "humans": sorted(set(ns.humans)),
            "worlds": worlds, "env_sets": {w: {**WORLDS[w][0], **extra} for w in worlds},
            "beep_override": getattr(ns, "beep_override", None), "knobs": knobs}


def _short(value) -> str:
    """A factor level as a folder-name fragment."""
    text = value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))
    return re.sub(r"[^A-Za-z0-9._=+-]", "-", text)


def _cli_value(value) -> str:
    """A value for ``train --set KEY=VALUE`` (parsed there as YAML; JSON is YAML)."""
    return value if isinstance(value, str) else json.dumps(value)


def expand_grid(policies: list[str], betas: list[float], seeds: list[int], factors: dict[str, list],
                fixed: dict, config: str | None = None) -> list[RunSpec]:
    """policy x beta x seed x every factor, seed by seed; SARL gets one point per seed and factor level."""
    for key in list(factors) + list(fixed):
        if key in AXES:
            raise ValueError(f"{key!r} is a grid axis: give it with --{key if key != 'seed' else 'seeds'}, "
                             "not with --set or --factor")
    for key in set(factors) & set(fixed):
        raise ValueError(f"{key!r} is given both as --set and as --factor: keep one")
    for key, levels in factors.items():
        if not isinstance(levels, list) or not levels:
            raise ValueError(f"--factor {key}={levels!r} is invalid: expected a YAML list of levels, "
                             f"e.g. --factor {key}=[a,b]")
    if len(set(seeds)) != len(seeds) or len(set(betas)) != len(betas):
        raise ValueError(f"--seeds {seeds} / --beta {betas}: each value once")
    keys = sorted(factors)
    specs = []
    # seed-major: an interrupted sweep has every policy, beta and factor level at its first seeds
    for seed in seeds:
        for policy in dict.fromkeys(policies):
            for beta in (betas if policy == "l2b_sarl" else [None]):
                for levels in itertools.product(*(factors[k] for k in keys)):
                    specs.append(RunSpec(policy, None if beta is None else float(beta), int(seed),
                                         dict(zip(keys, levels)), dict(fixed), config))
    return specs


def host_probe(n: int = 3_000_000) -> float:
    """Seconds of a fixed pure-Python loop on this process's core: how fast the host is right now. This
    VM's host has run the same code up to 1.75x slower from one hour to the next, so a sweep session's
    wall time is read beside the probe taken at its start and end."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i * i
    return round(time.perf_counter() - t0, 3)


# -- commands ----------------------------------------------------------------------------------
def _verb(*args: str) -> list[str]:
    return [sys.executable, "-m", "l2b_nav", *args]


def train_command(spec: RunSpec, run_dir: Path, resume: bool, workers: int = 1) -> list[str]:
    cmd = _verb("train", "--policy", spec.policy, "--seed", str(spec.seed), "--out", str(run_dir), "--quiet",
                "--workers", str(workers))  # the final table on the point's own cores
    if spec.beta is not None:
        cmd += ["--beta", f"{spec.beta:g}"]
    if spec.config:
        cmd += ["--config", str(spec.config)]
    if spec.overrides():
        cmd += ["--set", *(f"{k}={_cli_value(v)}" for k, v in spec.overrides().items())]
    return cmd + (["--resume"] if resume else [])


def stage_command(stage: str, spec: RunSpec, run_dir: Path, plan: EvalPlan) -> list[str]:
    model, out = str(run_dir / "model.pt"), str(run_dir / f"{stage}.json")
    if stage == "robustness":
        return _verb("robustness", "--policy", spec.policy, "--model", model, "--workers", str(plan.workers),
                     "--json", out, *plan.robustness_args)
    want = plan.stages()[stage]
    return _verb("eval", "--policy", spec.policy, "--model", model, "--stream", want["stream"],
                 "--first-case", str(want["first_case"]), "--cases", str(want["cases"]),
                 "--humans", *map(str, plan.humans), "--workers", str(plan.workers), "--json", out)


# -- what a run folder already holds -------------------------------------------------------------
def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def trained(run_dir: Path) -> bool:
    """train writes model.pt, then model.json: both present = training finished."""
    return (run_dir / "model.pt").is_file() and (run_dir / "model.json").is_file()


def model_sha(run_dir: Path) -> str | None:
    """The sha256 of a run's weights (its ``model.pt``); None if untrained."""
    return file_sha256(run_dir / "model.pt") if trained(run_dir) else None


def stage_done(stage: str, run_dir: Path, plan: EvalPlan, model_sha: str | None = None) -> bool:
    """A stage's JSON exists, was measured on this model (when it names one) and on the planned cases."""
    data = read_json(run_dir / f"{stage}.json")
    if data is None:
        return False
    if data.get("model_sha256") and model_sha and data["model_sha256"] != model_sha:
        return False
    want = plan.stages()[stage]
    same_cases = data.get("stream") == want["stream"] and data.get("first_case") == want["first_case"]
    if "worlds" in want:  # a robustness grid: its worlds and settings, each on the planned cases and densities
        worlds = data.get("worlds") or {}
        return (same_cases and data.get("cases") == want["cases"] and list(worlds) == want["worlds"]
                and data.get("beep_override") == want["beep_override"]
                and all(data.get(k) == v for k, v in want["knobs"].items())
                and all(w.get("env_set") == want["env_sets"][name]
                        and sorted(map(int, density_rows(w))) == want["humans"] for name, w in worlds.items()))
    rows = density_rows(data)
    return (same_cases and sorted(map(int, rows)) == sorted(plan.humans)
            and all(r.get("cases") == want["cases"] for r in rows.values()))


def run_state(run_dir: Path, plan: EvalPlan) -> str:
    """new (nothing yet) | resume (training started, not finished) | eval (trained, an evaluation
    missing or stale) | done (every evaluation there)."""
    if not trained(run_dir):
        return "resume" if (run_dir / "config.json").is_file() else "new"
    sha = file_sha256(run_dir / "model.pt")
    return "done" if all(stage_done(s, run_dir, plan, sha) for s in plan.stages()) else "eval"


def check_spec(run_dir: Path, spec: RunSpec) -> None:
    """A folder of an earlier sweep must hold the same grid point (same name, other --set: refuse)."""
    saved = read_json(run_dir / RUN_FILE)
    if saved is not None and saved.get("spec") != spec.to_dict():
        raise ValueError(f"run folder {run_dir} holds another grid point ({saved.get('spec')}) than "
                         f"{spec.to_dict()}: the --set / --config of this sweep changed; use a new --out "
                         "or delete that folder")


# -- one grid point ------------------------------------------------------------------------------
class StageError(RuntimeError):
    pass


def _libc_prctl():
    try:
        return ctypes.CDLL(None, use_errno=True).prctl if sys.platform == "linux" else None
    except (OSError, AttributeError):
        return None


_PRCTL = _libc_prctl()  # looked up before any fork: the child only calls it


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the stage process gets SIGTERM when the (Ray worker) process that started it dies, so
    a cancelled sweep leaves no orphaned training behind (its checkpoint stays for --resume)."""
    _PRCTL(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _run(cmd: list[str], log: Path, threads: int) -> tuple[float, float]:
    """Run one stage; (wall seconds, CPU seconds of the stage and its worker processes). A one-thread
    training's CPU seconds are about its wall time alone on an idle core, whatever shared the machine."""
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    t0 = time.time()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "a") as f:
        f.write(f"\n$ {' '.join(cmd)}\n")
        f.flush()
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=REPO_ROOT, env=env,
                            preexec_fn=_die_with_parent if _PRCTL else None).returncode
    if rc != 0:
        tail = "".join(log.read_text().splitlines(keepends=True)[-15:])
        raise StageError(f"exit status {rc} of: {' '.join(cmd)}\n(last lines of {log}):\n{tail}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return round(time.time() - t0, 1), round(cpu, 1)


def reuse_final_evaluation(run_dir: Path, plan: EvalPlan, model_sha: str) -> bool:
    """Write ``test.json`` from the final evaluation ``train`` stored in ``model.json`` (``eval --stored``)
    when it holds the planned test cases (the test stream from case 0, the planned N and cases per N):
    that table is what ``eval --stream test`` would measure again. False otherwise."""
    from ..eval.cli import stored_table  # no Ray, no torch: plain JSON

    want = plan.stages()["test"]
    if want["first_case"] != 0:
        return False
    try:
        out = stored_table(run_dir / "model.pt", plan.humans, want["cases"])
    except ValueError:
        return False
    if out["model_sha256"] != model_sha:
        return False
    (run_dir / "test.json").write_text(json.dumps(out, indent=2) + "\n")
    return stage_done("test", run_dir, plan, model_sha)


def run_point(spec: RunSpec, run_dir: Path, plan: EvalPlan) -> dict:
    """Train (or resume) and evaluate one grid point in ``run_dir``; returns what this session did."""
    run_dir.mkdir(parents=True, exist_ok=True)
    saved = read_json(run_dir / RUN_FILE) or {}
    session = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "host": os.uname().nodename,
               "state_before": run_state(run_dir, plan), "stages_s": {}, "stages_cpu_s": {}}
    record = {"spec": spec.to_dict(), "sessions": saved.get("sessions", []) + [session]}
    (run_dir / RUN_FILE).write_text(json.dumps(record, indent=2) + "\n")
    status = {"new": "trained", "resume": "resumed", "eval": "evaluated", "done": "skipped"}[session["state_before"]]
    try:
        if not trained(run_dir):
            resume = (run_dir / "config.json").is_file()
            session["stages_s"]["train"], session["stages_cpu_s"]["train"] = _run(
                train_command(spec, run_dir, resume, plan.workers), run_dir / "train.log", plan.workers)
        sha = file_sha256(run_dir / "model.pt")
        if not stage_done("test", run_dir, plan, sha) and reuse_final_evaluation(run_dir, plan, sha):
            session["stages_s"]["test"] = 0.0  # train's own final table: the same cases, nothing re-run
        for stage in plan.stages():
            if not stage_done(stage, run_dir, plan, sha):
                cmd = stage_command(stage, spec, run_dir, plan)
                session["stages_s"][stage], session["stages_cpu_s"][stage] = _run(cmd, run_dir / f"{stage}.log",
                                                                                  plan.workers)
                if not stage_done(stage, run_dir, plan, sha):
                    raise StageError(f"{stage}: {' '.join(cmd)} exited 0 but {run_dir / (stage + '.json')} "
                                     "does not hold the planned evaluation")
    except StageError as exc:
        status, session["error"] = "failed", str(exc)
    session["status"] = status
    session["wall_time_s"] = round(sum(session["stages_s"].values()), 1)
    (run_dir / RUN_FILE).write_text(json.dumps(record, indent=2) + "\n")
    return {"name": spec.name, **session}


# -- the index -------------------------------------------------------------------------------------
def _tables(data: dict | None) -> dict | None:
    if data is None:
        return None
    return {k: v for k, v in data.items() if k.isdigit() or k == "score"}


def collect_run(spec: RunSpec, sweep_dir: Path, plan: EvalPlan) -> dict:
    """One run's index entry, read from its folder."""
    run_dir = sweep_dir / spec.name
    model = read_json(run_dir / "model.json") or {}
    record = read_json(run_dir / RUN_FILE) or {}
    sha = model_sha(run_dir)
    evals = {s: read_json(run_dir / f"{s}.json") for s in plan.stages()}
    return {"name": spec.name, "dir": spec.name, "policy": spec.policy, "beta": spec.beta, "seed": spec.seed,
            "factors": spec.factors, "set": spec.fixed, "state": run_state(run_dir, plan),
            "config": read_json(run_dir / "config.json") or model.get("config"), "commit": model.get("commit"),
            "model": f"{spec.name}/model.pt" if trained(run_dir) else None, "model_sha256": sha,
            "weights": "kept" if trained(run_dir) else None,
            "train_wall_time_s": model.get("wall_time_s"), "final_eval_s": model.get("final_eval_s"),
            "sessions": record.get("sessions", []),
            "sweep_wall_time_s": round(sum(s.get("wall_time_s", 0.0) for s in record.get("sessions", [])), 1),
            "training_validation": _tables(model.get("validation")),
            "tables": {s: _tables(d) for s, d in evals.items()},
            "files": {s: f"{spec.name}/{s}.json" for s, d in evals.items() if d is not None}}


def write_index(sweep_dir: Path, index: dict) -> Path:
    path = sweep_dir / INDEX
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(index, indent=2) + "\n")
    tmp.replace(path)
    return path
