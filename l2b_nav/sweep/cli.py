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
    expected_wall_s,
    read_json,
    run_kind,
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
    p.add_argument("--max-runs", type=int, default=None, metavar="K",
                   help="start at most K runs in this call (in grid order); the others are left for the next call")
    p.add_argument("--time-budget", type=float, default=None, metavar="SECONDS",
                   help="start a run only while it is expected to finish within SECONDS of this call's start "
                        "(expected: the longest of the latest four runs of its policy and --factor levels in "
                        "sweep.json, or of this call's own once it has trained one; with none yet it starts "
                        "while time is left); running runs are never stopped, the others are left for a later "
                        "call. For a session or a cluster allocation of limited length")
    p.add_argument("--dry-run", action="store_true", help="print the grid and what each run still needs; run nothing")
    p.add_argument("--reindex", action="store_true",
                   help="rewrite sweep.json for this grid from what its run folders hold (e.g. after a sweep of "
                        "part of the grid); trains and evaluates nothing, starts no Ray")
    p.add_argument("--export", type=Path, default=None, metavar="DIR",
                   help="copy the sweep's index and every run's tables to DIR, e.g. docs/sweep, with the weights of "
                        "each beta's chosen run not bundled yet (sweep/publish.py); trains nothing")
    p.add_argument("--restore", type=Path, default=None, metavar="DIR",
                   help="put back into --out the finished runs of the export DIR (e.g. docs/sweep_fast), so the "
                        "sweep skips them: with their weights where DIR or l2b_nav/models has them (found by "
                        "sha256), else archived (tables only); trains nothing")
    p.add_argument("--adopt", type=Path, nargs="+", default=None, metavar="RUN_DIR",
                   help="take finished `train --out RUN_DIR` runs made by hand in as the grid points whose config "
                        "they have (all but the precision equal; sweep/publish.py); the next sweep evaluates "
                        "them; trains nothing")
    p.add_argument("--bundle", type=float, nargs="+", default=None, metavar="BETA",
                   help="install the chosen L2B-SARL run of each BETA as l2b_nav/models/l2b_sarl_beta<BETA>.pt "
                        "(rule: the highest training validation score; sweep/publish.py); trains nothing")
    p.add_argument("--bundle-sarl", action="store_true",
                   help="install the SARL run chosen by the same rule as l2b_nav/models/sarl_sweep.pt (the report's "
                        "figures find it there by sha256; sarl.pt stays); trains nothing")
    p.add_argument("--bundle-keep", default=None, metavar="SUFFIX",
                   help="--bundle / --bundle-sarl: a bundled file with other weights is first renamed "
                        "<name>_SUFFIX.pt (+ .json) instead of overwritten, e.g. --bundle-keep fastval, so that "
                        "the evaluations that name it stay reproducible")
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


def run_on_ray(ray, points: list, plan: EvalPlan, on_result, admit=None, slots=None, on_submit=None) -> list[str]:
    """One task per (spec, run_dir); ``on_result(result)`` as each finishes (any order).

    Without ``admit`` every point is submitted at once and Ray schedules them. With ``admit(spec) -> bool``
    the points are offered in grid order and submitted only if ``admit`` takes them; one it refuses stays
    in the queue and is offered again whenever a run finishes. ``slots()`` (optional) is how many points
    may run at once, counted again before each round. Returns the names of the points never submitted;
    ``on_submit()`` after each round that submitted one."""
    task = ray.remote(num_cpus=plan.workers, max_retries=0)(run_point)
    queue, pending = list(points), {}

    def fill():
        cap = None if slots is None else slots()
        submitted = False
        for item in list(queue):
            if cap is not None and len(pending) >= cap:
                break
            spec, run_dir = item
            if admit is not None and not admit(spec):
                continue
            queue.remove(item)
            pending[task.remote(spec, run_dir, plan)] = spec
            submitted = True
        if submitted and on_submit is not None:
            on_submit()

    fill()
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
        fill()
    return [spec.name for spec, _ in queue]


def budget_slots(ray, workers: int) -> int:
    """Runs of ``workers`` cores that fit on the cluster's live nodes now (at least 1)."""
    try:
        nodes = [n for n in ray.nodes() if n.get("Alive")]
    except Exception:  # noqa: BLE001 - a client without node listing: one run at a time
        nodes = []
    return max(1, sum(int((n.get("Resources") or {}).get("CPU", 0) // workers) for n in nodes))


class Admission:
    """Which runs a call with ``--max-runs`` / ``--time-budget`` starts (``run_on_ray``'s ``admit``).

    ``expected``: name -> seconds a run is expected to take (``grid.expected_wall_s``, from the index);
    ``kinds``: name -> ``grid.run_kind``. Once this call has trained a run of a kind, the longest such run
    of this call replaces the index's figure for the runs of that kind still to train (the same host, under
    the same load); runs to evaluate only keep the index's figure."""

    def __init__(self, max_runs: int | None, budget_s: float | None, expected: dict[str, float | None],
                 t0: float, clock=None, kinds: dict[str, str] | None = None, states: dict[str, str] | None = None):
        self.max_runs, self.budget_s, self.expected, self.t0 = max_runs, budget_s, expected, t0
        self.clock = clock or time.time
        self.kinds, self.states = kinds or {}, states or {}
        self.own: dict[str, list[float]] = {}  # kind -> wall times of the runs this call trained
        self.admitted, self.reasons = [], {}  # names started; name -> why it was not (yet)

    def observe(self, result: dict) -> None:
        """A finished run of this call (``run_point``'s result)."""
        kind = self.kinds.get(result.get("name"))
        if kind is not None and result.get("status") == "trained" and result.get("wall_time_s"):
            self.own.setdefault(kind, []).append(float(result["wall_time_s"]))

    def need(self, name: str) -> float | None:
        own = self.own.get(self.kinds.get(name))
        if own and self.states.get(name) in ("new", "resume"):
            return max(own)
        return self.expected.get(name)

    def __call__(self, spec) -> bool:
        if self.max_runs is not None and len(self.admitted) >= self.max_runs:
            self.reasons[spec.name] = f"--max-runs {self.max_runs} started already; the next call starts it"
            return False
        if self.budget_s is not None:
            left = self.budget_s - (self.clock() - self.t0)
            need = self.need(spec.name)
            if need is not None and need > self.budget_s:
                self.reasons[spec.name] = (f"expected {need:.0f} s, more than the whole --time-budget "
                                           f"{self.budget_s:g} s: give it a larger budget")
                return False
            if left <= 0 or (need is not None and need > left):
                self.reasons[spec.name] = (f"expected {need:.0f} s" if need is not None else "no estimate") + \
                    f", {max(left, 0.0):.0f} s of --time-budget {self.budget_s:g} s left; a later call starts it"
                return False
        self.reasons.pop(spec.name, None)
        self.admitted.append(spec.name)
        return True


def check_limits(args) -> None:
    if args.max_runs is not None and args.max_runs < 1:
        raise ValueError(f"--max-runs {args.max_runs} is invalid: expected an integer >= 1 (leave it out for all runs)")
    if args.time_budget is not None and not 0.0 < args.time_budget < float("inf"):
        raise ValueError(f"--time-budget {args.time_budget} is invalid: expected seconds > 0, e.g. 9000 for 2.5 h")


def publish(args: argparse.Namespace) -> int:
    from ..learn.planner import MODELS_DIR
    from . import publish as pub

    sweep_dir = args.out.resolve()
    if args.restore is not None:
        got = pub.restore(args.restore, sweep_dir, MODELS_DIR)
        print(f"restored {len(got['restored'])} runs with their weights into {sweep_dir} from {args.restore} "
              f"({', '.join(got['restored']) or 'none'}), {len(got['archived'])} archived (tables only, done); "
              f"already there: {len(got['present'])}; unfinished (to train): {len(got['to_train'])}")

    def show(name: str, c: dict, target: str) -> None:
        ranks = ", ".join(f"seed {x['seed']} {x['score']:.4f}" for x in c["candidates"])
        print(f"{name}: {c['chosen']['run']} -> l2b_nav/models/{target} "
              f"(sha256 {c['chosen']['model_sha256'][:12]}; candidates: {ranks})")
        if c.get("replaced"):
            print(f"  replaced sha256 {c['replaced']['model_sha256'][:12]}, "
                  + (f"kept as l2b_nav/models/{c['replaced']['kept_as']}" if c["replaced"]["kept_as"] else "not kept"))

    pub.check_keep_suffix(args.bundle_keep)
    if args.bundle is not None:
        bad = [b for b in args.bundle if not 0.0 < b <= 1.0]
        if bad:
            raise ValueError(f"--bundle {bad} is invalid: expected beta values in (0, 1]")
        if args.bundle_sarl and not pub.candidates(sweep_dir, None, "sarl"):  # install nothing if a part fails
            raise ValueError(f"--bundle-sarl: no finished SARL run in {sweep_dir}")
        out = pub.bundle(sweep_dir, args.bundle, MODELS_DIR, args.bundle_record, args.bundle_keep)
        print(f"rule: {out['rule']}")
        for beta, c in out["betas"].items():
            show(f"beta {beta}", c, f"l2b_sarl_beta{beta}.pt")
    if args.bundle_sarl:
        c = pub.bundle_sarl(sweep_dir, MODELS_DIR, args.bundle_record, args.bundle_keep)["sarl"]
        show("sarl", c, c["installed_as"])
    if args.export is not None:
        files = pub.export(sweep_dir, args.export, MODELS_DIR)
        weights = [f for f in files if f.suffix == ".pt"]
        print(f"exported {len(files)} files to {args.export} (weights of the {len(weights)} chosen runs not "
              "bundled yet)")
    return 0


def main(args: argparse.Namespace) -> int:
    t0 = time.time()
    publishing = [f for f, on in (("--export", args.export is not None), ("--bundle", args.bundle is not None),
                                  ("--bundle-sarl", args.bundle_sarl), ("--restore", args.restore is not None)) if on]
    if args.bundle_keep is not None and args.bundle is None and not args.bundle_sarl:
        raise ValueError("--bundle-keep given without --bundle / --bundle-sarl")
    if args.adopt and publishing:
        raise ValueError(f"--adopt with {', '.join(publishing)}: give --adopt in a call of its own")
    if args.export is not None or args.bundle is not None or args.bundle_sarl or args.restore is not None:
        return publish(args)
    address = check_address(args.address)
    check_limits(args)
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
    if args.adopt:
        from .publish import adopt

        if args.dry_run or args.reindex:
            raise ValueError("--adopt trains and evaluates nothing: give it without --dry-run / --reindex")

        for src in args.adopt:
            print(f"adopted {src} as {adopt(src, specs, sweep_dir).name}")
        return 0
    states = {spec.name: run_state(run_dir, plan) for spec, run_dir in points}
    todo = [(spec, d) for spec, d in points if states[spec.name] != "done"]
    print(f"sweep {sweep_dir}: {len(points)} runs, {len(points) - len(todo)} done (skipped), "
          f"{sum(s == 'resume' for s in states.values())} to resume, {sum(s == 'eval' for s in states.values())} "
          f"to evaluate, {sum(s == 'new' for s in states.values())} to train", flush=True)
    old = read_json(sweep_dir / INDEX) or {}
    kinds = {r["name"]: run_kind(r.get("policy"), r.get("factors") or {}) for r in old.get("runs", [])}
    kinds.update({spec.name: run_kind(spec.policy, spec.factors) for spec, _ in points})
    expected = {spec.name: expected_wall_s(old.get("sessions", []), kinds, kinds[spec.name], states[spec.name])
                for spec, _ in todo}
    for name, state in states.items():
        guess = expected.get(name)
        print(f"  {name:<40} {state}" + (f" (expected {guess:.0f} s)" if guess is not None and
                                           args.time_budget is not None else ""))
    if args.dry_run:
        return 0
    if args.reindex:
        if args.max_runs is not None or args.time_budget is not None:
            raise ValueError("--reindex trains nothing: give it without --max-runs / --time-budget")
        todo = []

    from ..provenance import git_commit

    sweep_dir.mkdir(parents=True, exist_ok=True)
    session = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "argv": sys.argv[1:],
               "commit": git_commit(), "address": address or "local",
               "reindex": bool(args.reindex), "submitted": [s.name for s, _ in todo],
               "skipped": [s.name for s, _ in points if states[s.name] == "done"], "results": {}}
    index = {"format": 1, "grid": {"policy": args.policy, "beta": args.beta, "seeds": args.seeds,
                                   "factors": factors, "set": fixed, "config": config},
             "eval": plan.__dict__, "sessions": old.get("sessions", []) + [session], "runs": []}

    admit = slots = None  # --max-runs / --time-budget: which runs this call starts (Admission)
    if todo and (args.max_runs is not None or args.time_budget is not None):
        admit = Admission(args.max_runs, args.time_budget, expected, t0, clock=time.time, kinds=kinds, states=states)
        session["submitted"], session["deferred"] = [], {}
        session["limits"] = {"max_runs": args.max_runs, "time_budget_s": args.time_budget, "expected_s": expected}

    def refresh():
        session["wall_time_s"] = round(time.time() - t0, 1)
        if admit is not None:
            session["submitted"] = list(admit.admitted)
            session["deferred"] = {n: why for n, why in admit.reasons.items() if n not in admit.admitted}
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
            if admit is not None:
                admit.observe(result)
            session["results"][result["name"]] = {k: result.get(k) for k in ("status", "stages_s", "stages_cpu_s",
                                                                              "wall_time_s", "host", "error")}
            stages = result.get("stages_s") or {}
            of = len(todo) if admit is None else f"{len(admit.admitted)} started"
            print(f"[{finished}/{of}] {result['name']}: {result['status']} ({result.get('wall_time_s')} s"
                  + "".join(f", {k} {v} s" for k, v in stages.items()) + ")", flush=True)
            if result.get("error"):
                print(result["error"], file=sys.stderr, flush=True)
            refresh()

        if args.time_budget is not None:  # a run must start when admitted, or the budget check means nothing
            def slots():
                return budget_slots(ray, plan.workers)

            session["limits"]["slots"] = slots()
        try:
            left = run_on_ray(ray, todo, plan, on_result, admit, slots, refresh)
        finally:
            ray.shutdown()
        if admit is not None:
            session["deferred"] = {n: admit.reasons.get(n, "") for n in left}
            for name, why in session["deferred"].items():
                print(f"deferred {name}: {why}", flush=True)
        session["host_probe_s"]["end"] = host_probe()
    refresh()
    failed = [n for n, r in session["results"].items() if r["status"] == "failed"]
    deferred = session.get("deferred") or {}
    print(f"wrote {sweep_dir / 'sweep.json'} ({time.time() - t0:.1f} s; {len(failed)} failed"
          f"{': ' + ', '.join(failed) if failed else ''}" + (f"; {len(deferred)} deferred" if deferred else "") + ")")
    return 1 if failed else 0
