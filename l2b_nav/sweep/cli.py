"""``python -m l2b_nav sweep``: train and evaluate a policy x beta x seed x factor grid on Ray.

Each grid point is one Ray task holding ``--cpus-per-run`` cores (default 1: one single-threaded
training per core); the task runs ``train`` (``--resume`` after an interruption), then ``eval`` on
the validation and test streams and, with ``--robustness``, the ``robustness`` verb, each as a
subprocess. Points whose folder already holds every result are skipped without starting Ray.
``SWEEP_DIR/sweep.json`` indexes runs, configs, commits, wall times and tables; it is rewritten
after every finished point, so an interrupted sweep leaves a valid index.

Example (the issue's 4 beta x 4 seeds L2B-SARL + 4 SARL seeds)::

    python -m l2b_nav sweep --out sweeps/beta --policy l2b_sarl sarl --beta 0.1 0.2 0.3 0.4 --seeds 0 1 2 3
"""
from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
import time
from pathlib import Path

from ..cli_args import parse_key_values
from .grid import (
    INDEX,
    EvalPlan,
    check_spec,
    collect_run,
    expand_grid,
    read_json,
    run_point,
    run_state,
    write_index,
)

POLICIES = ("l2b_sarl", "sarl")
RAY_PIN = "2.61.0"  # requirements.txt


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.description = __doc__.split("\n\n")[0]
    p.add_argument("--out", type=Path, required=True, help="sweep folder: one sub-folder per run + sweep.json")
    p.add_argument("--policy", nargs="+", choices=POLICIES, default=list(POLICIES), help="policies of the grid")
    p.add_argument("--beta", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.4],
                   help="Eq. 7 beta values for l2b_sarl (sarl has no beep: one run per seed)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3], help="training seeds")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="training overrides shared by every run (as `train --set`), e.g. rl_episodes=2000")
    p.add_argument("--factor", nargs="*", default=[], metavar="KEY=[V1,V2]",
                   help="one more grid axis per item: a training key (or env.KEY) and a YAML list of levels, "
                        "e.g. --factor env.reaction=[evac,gaussian]")
    p.add_argument("--config", type=Path, default=None, help="training YAML (default: train's config/train.yaml)")
    p.add_argument("--humans", type=int, nargs="+", default=[5, 10, 15, 20], help="densities N of the evaluations")
    p.add_argument("--val-cases", type=int, default=500, help="validation cases per N (model selection)")
    p.add_argument("--val-first-case", type=int, default=2000,
                   help="first validation case (training validates on cases 0..val_cases-1: stay clear)")
    p.add_argument("--test-cases", type=int, default=500, help="test cases per N (reporting)")
    p.add_argument("--test-first-case", type=int, default=0, help="first test case")
    p.add_argument("--robustness", action="store_true",
                   help="also run `python -m l2b_nav robustness --policy P --model M --workers W --json R` "
                        "on every run")
    p.add_argument("--robustness-args", default="", metavar="'ARGS'",
                   help="extra arguments of the robustness verb, one quoted string: --robustness-args='--cases 100'")
    p.add_argument("--address", default=None,
                   help="Ray cluster: auto (the cluster this machine belongs to), HOST:PORT or ray://HOST:PORT "
                        "(Ray client; needs ray[client]). Default: start a local Ray. On a cluster, --out must "
                        "be a shared folder and every node needs this checkout installed")
    p.add_argument("--num-cpus", type=int, default=None, help="cores of the local Ray (default: all)")
    p.add_argument("--cpus-per-run", type=int, default=1,
                   help="cores one run holds (its training is single-threaded; evals use this many workers)")
    p.add_argument("--dry-run", action="store_true", help="print the grid and what each run still needs; run nothing")
    p.add_argument("--bundle", type=float, nargs="+", default=None, metavar="BETA",
                   help="install the chosen L2B-SARL run of each BETA as l2b_nav/models/l2b_sarl_beta<BETA>.pt "
                        "(rule: the highest training validation score; sweep/bundle.py); trains nothing")
    p.add_argument("--bundle-sarl", action="store_true",
                   help="install the SARL run chosen by the same rule as l2b_nav/models/sarl_sweep.pt (the report's "
                        "figures find it there by sha256; sarl.pt stays); trains nothing")
    p.add_argument("--bundle-record", type=Path, default=None, metavar="JSON",
                   help="--bundle / --bundle-sarl: also write the candidates and the choice per beta here")


def check_address(address: str | None) -> str | None:
    if address is None or address == "auto":
        return address
    if re.fullmatch(r"(ray://)?[A-Za-z0-9_.-]+:\d+", address):
        return address
    raise ValueError(f"--address {address!r} is invalid: expected auto, HOST:PORT or ray://HOST:PORT "
                     "(or leave it out for a local Ray)")


def plan_from_args(args) -> EvalPlan:
    for name in ("val_cases", "test_cases", "cpus_per_run"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} {getattr(args, name)} is invalid: expected an integer >= 1")
    for name in ("val_first_case", "test_first_case"):
        if getattr(args, name) < 0:
            raise ValueError(f"--{name.replace('_', '-')} {getattr(args, name)} is invalid: expected an integer >= 0")
    bad = [n for n in args.humans if not 0 <= n <= 50]
    if bad:
        raise ValueError(f"--humans {bad} is invalid: expected integers in [0, 50]")
    if args.robustness:
        from ..__main__ import VERBS

        if "robustness" not in VERBS:
            raise ValueError("--robustness: this checkout has no `python -m l2b_nav robustness` verb yet; "
                             "run the sweep without --robustness")
    elif args.robustness_args:
        raise ValueError("--robustness-args given without --robustness")
    plan = EvalPlan(humans=list(args.humans), val_cases=args.val_cases, val_first_case=args.val_first_case,
                    test_cases=args.test_cases, test_first_case=args.test_first_case, robustness=args.robustness,
                    robustness_args=shlex.split(args.robustness_args), workers=args.cpus_per_run)
    plan.stages()  # --robustness-args that the verb's parser or world names refuse fail here, before any run
    return plan


def check_keys(keys) -> None:
    """--set / --factor keys must be training keys or env.<name>: fail before any run starts."""
    import dataclasses

    from ..learn.train import TrainConfig
    from ..sim.config import EnvConfig

    train_keys = {f.name for f in dataclasses.fields(TrainConfig)}
    env_keys = set(EnvConfig().to_dict())
    for key in keys:
        if key.startswith("env.") and key[4:] not in env_keys:
            raise ValueError(f"{key}: unknown environment parameter (known: {sorted(env_keys)})")
        if not key.startswith("env.") and key not in train_keys:
            raise ValueError(f"{key}: unknown training parameter (see config/train.yaml)")


def start_ray(address: str | None, num_cpus: int | None):
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError:
        raise ValueError(f"the sweep needs Ray: .venv/bin/pip install ray=={RAY_PIN} (or make venv)") from None
    kwargs = {"include_dashboard": False, "log_to_driver": False}
    try:
        if address is None:
            ray.init(num_cpus=num_cpus or os.cpu_count() or 1, **kwargs)
        else:
            ray.init(address=address, log_to_driver=False)
    except ImportError as exc:  # the Ray client (ray://) needs grpcio
        raise ValueError(f"--address {address}: {exc}; install the client with "
                         f"pip install 'ray[client]=={RAY_PIN}'") from None
    except ConnectionError as exc:
        raise ValueError(f"--address {address}: no Ray cluster there ({exc}); start one with `ray start --head` "
                         "or leave --address out for a local Ray") from None
    return ray


def run_on_ray(ray, points: list, plan: EvalPlan, on_result) -> None:
    """One task per (spec, run_dir), all submitted at once (Ray schedules them on the free cores);
    ``on_result(result)`` as each finishes (any order). A task whose worker died is a failed result."""
    task = ray.remote(num_cpus=plan.workers, max_retries=0)(run_point)
    pending = {task.remote(spec, run_dir, plan): spec for spec, run_dir in points}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            spec = pending.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayError as exc:  # the worker died (killed, out of memory, node lost)
                result = {"name": spec.name, "status": "failed", "error": f"Ray task failed: {exc}",
                          "wall_time_s": None}
            on_result(result)


def install(args: argparse.Namespace) -> int:
    """``--bundle`` / ``--bundle-sarl``: install the chosen runs of the sweep folder as bundled models."""
    from ..learn.planner import MODELS_DIR
    from . import bundle as bun

    sweep_dir = args.out.resolve()

    def show(name: str, c: dict, target: str) -> None:
        ranks = ", ".join(f"seed {x['seed']} {x['score']:.4f}" for x in c["candidates"])
        print(f"{name}: {c['chosen']['run']} -> l2b_nav/models/{target} "
              f"(sha256 {c['chosen']['model_sha256'][:12]}; candidates: {ranks})")
        if c.get("replaced"):
            print(f"  replaced sha256 {c['replaced']['model_sha256'][:12]}")

    if args.bundle is not None:
        bad = [b for b in args.bundle if not 0.0 < b <= 1.0]
        if bad:
            raise ValueError(f"--bundle {bad} is invalid: expected beta values in (0, 1]")
        if args.bundle_sarl and not bun.candidates(sweep_dir, None, "sarl"):  # install nothing if a part fails
            raise ValueError(f"--bundle-sarl: no finished SARL run in {sweep_dir}")
        out = bun.bundle(sweep_dir, args.bundle, MODELS_DIR, args.bundle_record)
        print(f"rule: {out['rule']}")
        for beta, c in out["betas"].items():
            show(f"beta {beta}", c, f"l2b_sarl_beta{beta}.pt")
    if args.bundle_sarl:
        c = bun.bundle_sarl(sweep_dir, MODELS_DIR, args.bundle_record)["sarl"]
        show("sarl", c, c["installed_as"])
    return 0


def main(args: argparse.Namespace) -> int:
    t0 = time.time()
    if args.bundle_record is not None and args.bundle is None and not args.bundle_sarl:
        raise ValueError("--bundle-record given without --bundle / --bundle-sarl")
    if args.bundle is not None or args.bundle_sarl:
        return install(args)
    address = check_address(args.address)
    plan = plan_from_args(args)
    fixed = parse_key_values(args.set, "--set")
    factors = parse_key_values(args.factor, "--factor")
    check_keys(list(fixed) + list(factors))
    if args.config is not None and not args.config.is_file():
        raise ValueError(f"--config {args.config} does not exist")
    config = str(args.config.resolve()) if args.config else None
    specs = expand_grid(args.policy, args.beta, args.seeds, factors, fixed, config)
    sweep_dir = args.out.resolve()
    points = [(spec, sweep_dir / spec.name) for spec in specs]
    for spec, run_dir in points:
        check_spec(run_dir, spec)
    states = {spec.name: run_state(run_dir, plan) for spec, run_dir in points}
    todo = [(spec, d) for spec, d in points if states[spec.name] != "done"]
    print(f"sweep {sweep_dir}: {len(points)} runs, {len(points) - len(todo)} done (skipped), "
          f"{sum(s == 'resume' for s in states.values())} to resume, {sum(s == 'eval' for s in states.values())} "
          f"to evaluate, {sum(s == 'new' for s in states.values())} to train", flush=True)
    for name, state in states.items():
        print(f"  {name:<40} {state}")
    if args.dry_run:
        return 0

    from ..provenance import git_commit

    sweep_dir.mkdir(parents=True, exist_ok=True)
    old = read_json(sweep_dir / INDEX) or {}
    session = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "argv": sys.argv[1:],
               "commit": git_commit(), "address": address or "local", "submitted": [s.name for s, _ in todo],
               "skipped": [s.name for s, _ in points if states[s.name] == "done"], "results": {}}
    index = {"format": 1, "grid": {"policy": args.policy, "beta": args.beta, "seeds": args.seeds,
                                   "factors": factors, "set": fixed, "config": config},
             "eval": plan.__dict__, "sessions": old.get("sessions", []) + [session], "runs": []}

    def refresh():
        session["wall_time_s"] = round(time.time() - t0, 1)
        index["runs"] = [collect_run(spec, sweep_dir, plan) for spec, _ in points]
        write_index(sweep_dir, index)

    refresh()
    if todo:
        from .grid import host_probe

        session["host_probe_s"] = {"start": host_probe()}
        ray = start_ray(address, args.num_cpus)
        session["ray"] = {"version": ray.__version__, "resources": ray.cluster_resources()}
        finished = 0

        def on_result(result):
            nonlocal finished
            finished += 1
            session["results"][result["name"]] = {k: result.get(k) for k in ("status", "stages_s", "stages_cpu_s",
                                                                              "wall_time_s", "host", "error")}
            stages = result.get("stages_s") or {}
            print(f"[{finished}/{len(todo)}] {result['name']}: {result['status']} ({result.get('wall_time_s')} s"
                  + "".join(f", {k} {v} s" for k, v in stages.items()) + ")", flush=True)
            if result.get("error"):
                print(result["error"], file=sys.stderr, flush=True)
            refresh()

        try:
            run_on_ray(ray, todo, plan, on_result)
        finally:
            ray.shutdown()
        session["host_probe_s"]["end"] = host_probe()
    refresh()
    failed = [n for n, r in session["results"].items() if r["status"] == "failed"]
    print(f"wrote {sweep_dir / 'sweep.json'} ({time.time() - t0:.1f} s; {len(failed)} failed"
          f"{': ' + ', '.join(failed) if failed else ''})")
    return 1 if failed else 0
