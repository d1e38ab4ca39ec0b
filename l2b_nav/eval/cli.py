"""``python -m l2b_nav eval``: the paper's Table I on fixed test cases (design doc §3.2)."""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from .. import PACKAGE_DIR
from ..cli_args import parse_key_values
from ..learn.progress import DEPLOYED_TIEBREAK, DEPLOYED_WINDOW, FREE_RADIUS, check_tiebreak, check_window
from ..learn.progress import summary as guard_summary
from ..provenance import file_sha256
from ..sim.config import EnvConfig
from ..sim.metrics import density_rows, format_table, summarize
from .robot_loop import LOOPS, MAX_LATENCY, SUBSTEPS, check_latency, lag_substeps
from .runner import episode_env, run_case, run_cases

POLICY_CHOICES = ("l2b_sarl", "sarl", "orca")
#: --env-set keys that change only the world (how pedestrians answer a beep), never what a trained planner
#: assumes: its predictor and response tracker keep the reaction model of the model's metadata
WORLD_ONLY = ("reaction", "compliance", "escape_speed",
              "sensor_range", "fov", "occlusion", "position_noise", "miss_rate")  # + what the robot's sensor gives
#: --env-set keys of the robot's kinematics (``sim.kinematics``): for a holonomic model with kinematics=unicycle they
#: go to the world only, and the model drives the unicycle through ``learn.tracker`` (issue 38's baseline)
KINEMATIC_KEYS = ("kinematics", "omega_max", "accel_max", "angular_accel_max")
DEFAULT_LATENCY = 0.1  # s, --loop robot: a robot's tracker and control loop (issue 39)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", choices=POLICY_CHOICES, required=True)
    p.add_argument("--beta", type=float, default=None, help="pick the bundled L2B-SARL model of this beta")
    p.add_argument("--model", type=Path, default=None, help="model file (overrides the bundled one)")
    p.add_argument("--humans", type=int, nargs="+", default=[5, 10, 15, 20], help="densities N")
    p.add_argument("--cases", type=int, default=500, help="cases per N")
    p.add_argument("--first-case", type=int, default=0, help="index K of the first case of the stream")
    p.add_argument("--stream", choices=("test", "val"), default="test",
                   help="case stream: test (reporting) or val (model selection and tuning)")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--plots", type=Path, default=None, help="write trajectory PNGs of chosen cases here")
    p.add_argument("--plot-cases", type=int, nargs="*", default=[0, 1, 2], help="case offsets to plot")
    p.add_argument("--env-set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="evaluate in a world with these env parameters changed (e.g. compliance=0.5 reaction=steer, "
                        "sensing: sensor_range=4 fov=180 occlusion=true position_noise=0.05 miss_rate=0.1; "
                        f"{', '.join(WORLD_ONLY)} change the world only, not what a trained planner assumes; "
                        "kinematics=unicycle picks the bundled differential-drive model, and with a holonomic --model "
                        "drives that model's commands through learn.tracker: the holonomic-policy baseline)")
    add_decision_guards(p)
    p.add_argument("--loop", choices=LOOPS, default="lockstep",
                   help="lockstep: one decision per 0.25 s world step on the exact state (every table); robot: the "
                        "policy node's rate trigger on a robot (eval.robot_loop): the world in 0.05 s substeps, a "
                        "decision every 0.25 s on the observation --latency seconds old, pedestrians predicted to "
                        "the decision, the command applied from then on")
    p.add_argument("--latency", type=float, default=None, metavar="S",
                   help=f"--loop robot: age of the observation at each decision, seconds in [0, {MAX_LATENCY:g}] "
                        f"(rounded up to the 0.05 s substep; default {DEFAULT_LATENCY:g})")
    p.add_argument("--env", type=Path, default=None, help="env YAML for the orca baseline (default config/env.yaml)")
    p.add_argument("--stored", action="store_true",
                   help="write the model's own final test table (measured by train on test cases 0..cases-1, kept "
                        "in its .json) with its sha256 instead of running it again; the request must match that table")


def add_decision_guards(p: argparse.ArgumentParser) -> None:
    """``--stall-window`` and ``--goal-tiebreak``: the policy node's layers over the planner's decisions
    (``learn.progress``), on by default with the node's values; 0 turns each off (the learnt decision alone)."""
    p.add_argument("--stall-window", type=float, default=DEPLOYED_WINDOW, metavar="S",
                   help=f"freezing-robot guard (learn.progress): {guard_summary('S seconds')}; 0 = off "
                        f"(default {DEPLOYED_WINDOW:g}, as the policy node)")
    p.add_argument("--goal-tiebreak", type=float, default=DEPLOYED_TIEBREAK, metavar="M",
                   help=f"goal tie-break (learn.progress): where no pedestrian is within {FREE_RADIUS:g} m, take the "
                        f"action nearest the goal among those scoring within M of the best; 0 = off (default "
                        f"{DEPLOYED_TIEBREAK:g}, as the policy node)")


def decision_guards_of(planner) -> dict:
    """The eval JSON's ``stall_window`` and ``goal_tiebreak`` of a planner (None: a policy without them)."""
    return {name: getattr(planner, name, None) for name in ("stall_window", "goal_tiebreak")}


def _load_trained(policy, beta, model, env_set=None, stall_window=DEPLOYED_WINDOW, goal_tiebreak=DEPLOYED_TIEBREAK):
    """The planner the policy node deploys (its guards by default), in the world of ``env_set``."""
    from ..learn.planner import load_planner

    if env_set and "beep" in env_set:
        raise ValueError(f"--env-set beep={env_set['beep']} is invalid: a trained model's action set is fixed")
    # the bundled model of the world's kinematics; a holonomic --model in a unicycle world is tracked (below)
    planner = load_planner(policy, beta, model, num_threads=1, stall_window=stall_window,
                           goal_tiebreak=goal_tiebreak, kinematics=(env_set or {}).get("kinematics", "holonomic"))
    env_set = dict(env_set or {})
    # how pedestrians answer a beep is the world's business: the planner keeps what it was trained to assume
    world_set = {k: env_set.pop(k) for k in WORLD_ONLY if k in env_set}
    kinematics = env_set.get("kinematics", planner.env_cfg.kinematics)
    tracked = kinematics != planner.env_cfg.kinematics
    if tracked and planner.env_cfg.unicycle:
        raise ValueError(f"--env-set kinematics={kinematics} is invalid for a unicycle model: it drives a "
                         "differential-drive robot only (evaluate a holonomic model there)")
    if tracked:  # the holonomic model on a differential drive: the robot's kinematics are the world's
        world_set.update({k: env_set.pop(k) for k in KINEMATIC_KEYS if k in env_set})
    if env_set:
        planner.env_cfg = planner.env_cfg.replace(**env_set)
    if env_set or world_set:
        planner.meta = {**planner.meta, "env_set": {**env_set, **world_set}}
    planner.world_set = world_set  # runner.episode_env builds the evaluation world with these
    if tracked:
        from ..learn.tracker import TrackedPlanner

        planner = TrackedPlanner(planner, planner.env_cfg.replace(**world_set))
        planner.meta = {**planner.meta, "tracker": "learn.tracker: a holonomic model on a differential drive"}
    return planner


def _rebuild(state_dict, meta, stall_window, goal_tiebreak):
    from ..learn.network import ValueNetwork
    from ..learn.planner import Planner

    net = ValueNetwork(**meta["network"])
    net.load_state_dict(state_dict)
    planner = Planner.from_meta(net, meta)
    planner.stall_window, planner.goal_tiebreak = stall_window, goal_tiebreak
    return planner


def _orca(env_dict):
    from ..learn.orca_policy import OrcaPolicy

    return OrcaPolicy(EnvConfig.from_dict(env_dict))


def evaluate(loader, loader_args, densities, cases, first_case=0, workers=None, stream="test",
             latency: float | None = None) -> dict:
    """Every (N, case) of the request, lockstep, or with ``latency`` [s] in the policy node's robot loop."""
    if cases < 1:
        raise ValueError(f"--cases={cases} is invalid: expected an integer >= 1")
    if first_case < 0:
        raise ValueError(f"--first-case={first_case} is invalid: expected an integer >= 0")
    for n in densities:
        if not 0 <= n <= 50:
            raise ValueError(f"--humans {n} is invalid: expected integers in [0, 50]")
    eps = run_cases(loader, loader_args, list(densities), list(range(first_case, first_case + cases)), stream,
                    workers, latency)
    return {str(n): {**summarize(e), "outcomes": [x["outcome"] for x in e]} for n, e in eps.items()}


def evaluate_planner(planner, densities, cases, first_case=0, workers=None) -> dict:
    """Exact evaluation of an in-memory planner with its guards (``train``'s final table)."""
    meta = {**planner.meta, **planner.file_signature()}
    return evaluate(_rebuild, ({k: v.clone() for k, v in planner.net.state_dict().items()}, meta,
                               planner.stall_window, planner.goal_tiebreak), densities, cases, first_case, workers)


def provenance(model: str | None) -> dict:
    """What an eval JSON names: the model file's sha256 and the code's commit."""
    from ..provenance import git_commit

    return {"model_sha256": file_sha256(model) if model else None, "commit": git_commit()}


def _model_file(args: argparse.Namespace) -> Path:
    """The model file an evaluation names: --model (a run folder means its model.pt), else the bundled one."""
    from ..learn.planner import bundled_model_path

    kinematics = parse_key_values(args.env_set, "--env-set").get("kinematics", "holonomic")
    model = Path(args.model) if args.model else bundled_model_path(args.policy, args.beta, kinematics)
    return model / "model.pt" if model.is_dir() else model


def _main_stored(args: argparse.Namespace) -> int:
    changed = [flag for flag, on in (("--env-set", args.env_set), ("--stream val", args.stream != "test"),
                                     ("--first-case", args.first_case != 0), ("--policy orca", args.policy == "orca"),
                                     ("--plots", args.plots), ("--loop robot", args.loop != "lockstep")) if on]
    if changed:
        raise ValueError(f"--stored gives the model's own test table as trained; {', '.join(changed)} asks for "
                         "another evaluation: run it without --stored")
    model = _model_file(args)
    result = stored_table(model, args.humans, args.cases)
    if result["policy"] != args.policy:
        raise ValueError(f"--stored: {model} is a {result['policy']} model, not --policy {args.policy}")
    guards = (args.stall_window, args.goal_tiebreak)
    if (result["stall_window"], result["goal_tiebreak"]) != guards:
        raise ValueError(f"--stored: {model}'s table was measured with --stall-window {result['stall_window']:g} "
                         f"--goal-tiebreak {result['goal_tiebreak']:g}, not {guards[0]:g} / {guards[1]:g}: pass "
                         "those, or run the evaluation without --stored")
    print(format_table(result, f"{args.policy} (beta={result['beta']}) stored test table of {model}"))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def stored_table(model: Path, humans: list[int], cases: int) -> dict:
    """The final test table ``train`` stored in ``model``'s metadata, as eval JSON (sha256, commit of the
    training run), for test cases 0..cases-1 at densities ``humans``; ValueError when it holds other cases."""
    meta_path = Path(model).with_suffix(".json")
    if not meta_path.is_file():
        raise ValueError(f"--stored: {meta_path} does not exist: a model written by train has it")
    meta = json.loads(meta_path.read_text())
    rows = density_rows(meta.get("evaluation") or {})
    held = sorted(map(int, rows)), sorted({r.get("cases") for r in rows.values()})
    if held != (sorted(humans), [cases]):
        raise ValueError(f"--stored: {meta_path} holds N={held[0]} with {held[1]} test cases per N, "
                         f"not N={sorted(humans)} with {cases}: pass those --humans/--cases, or run the "
                         "evaluation without --stored")
    return {**rows, "policy": meta.get("policy"), "beta": meta.get("beta"), "model": str(model),
            "model_sha256": file_sha256(model), "commit": meta.get("commit"), "stream": "test", "first_case": 0,
            "source": "the model's metadata (evaluation: train's final table on these cases)",
            # the guards of train's final table (models from before it recorded them: the learnt decision alone)
            "stall_window": meta.get("final_eval_guards", {}).get("stall_window", 0.0),
            "goal_tiebreak": meta.get("final_eval_guards", {}).get("goal_tiebreak", 0.0),
            "wall_time_s": meta.get("final_eval_s")}


def loop_latency(args: argparse.Namespace) -> float | None:
    """--loop and --latency: the robot loop's latency [s], None for lockstep; one-line errors."""
    if args.loop == "lockstep":
        if args.latency is not None:
            raise ValueError(f"--latency {args.latency:g} needs --loop robot: lockstep decides on the exact state")
        return None
    if args.policy == "orca":
        raise ValueError("--loop robot runs the policy node's loop: use --policy l2b_sarl or sarl (the node runs no "
                         "ORCA)")
    if args.plots:
        raise ValueError("--plots draws lockstep episodes: drop --plots, or --loop robot")
    return check_latency(DEFAULT_LATENCY if args.latency is None else args.latency)


def loop_fields(latency: float | None, time_step: float) -> dict:
    """The eval JSON's ``loop`` (and, for the robot loop, ``latency`` asked for and ``latency_applied``, rounded up
    to the substep, ``substeps``, ``control_rate``)."""
    if latency is None:
        return {"loop": "lockstep"}
    substep = time_step / SUBSTEPS
    return {"loop": "robot", "latency": latency, "latency_applied": round(lag_substeps(latency, substep) * substep, 9),
            "substeps": SUBSTEPS, "control_rate": 1.0 / time_step}


def check_decision_guards(stall_window, goal_tiebreak) -> None:
    """--stall-window and --goal-tiebreak: one-line errors."""
    check_tiebreak(goal_tiebreak, "--goal-tiebreak")
    check_window(stall_window, "--stall-window")


def _parse_env_set(items: list[str]) -> dict:
    out = parse_key_values(items, "--env-set")
    EnvConfig.from_dict({**EnvConfig().to_dict(), **out})  # validates names and values
    return out


def main(args: argparse.Namespace) -> int:
    t0 = time.time()
    if getattr(args, "stored", False):
        return _main_stored(args)
    env_set = _parse_env_set(args.env_set)
    latency = loop_latency(args)
    if args.policy == "orca":
        env_path = args.env or PACKAGE_DIR.parent / "config" / "env.yaml"
        env_cfg = EnvConfig.from_yaml(env_path) if Path(env_path).is_file() else EnvConfig()
        if args.beta is not None:
            env_cfg = env_cfg.replace(beta=args.beta)
        env_cfg = env_cfg.replace(**env_set)
        loader, largs = _orca, (env_cfg.to_dict(),)
        planner = _orca(env_cfg.to_dict())
        model = None
    else:
        if args.policy == "sarl" and args.beta is not None and args.model is None:
            raise ValueError("--beta selects an L2B-SARL model; SARL has no beep and one bundled model")
        check_decision_guards(args.stall_window, args.goal_tiebreak)
        largs = (args.policy, args.beta, args.model, env_set, args.stall_window, args.goal_tiebreak)
        planner = _load_trained(*largs)
        loader = _load_trained
        model = str(_model_file(args))
    result = evaluate(loader, largs, args.humans, args.cases, args.first_case, args.workers, args.stream, latency)
    beta = planner.env_cfg.beta if args.policy == "l2b_sarl" else None
    result.update({"policy": args.policy, "beta": beta, "model": model, **provenance(model),
                   "value_bound": None if args.policy == "orca" else bool(planner.meta.get("value_bound", False)),
                   "response_tracking": bool(getattr(planner, "response_tracking", False)),
                   "compliance_prior": getattr(planner, "compliance_prior", None),
                   "response_pooling": getattr(planner, "response_pooling", None),
                   **decision_guards_of(planner),
                   "tracker": (planner.meta or {}).get("tracker"),
                   **loop_fields(latency, planner.env_cfg.time_step),
                   "env_set": args.env_set, "stream": args.stream, "first_case": args.first_case,
                   "wall_time_s": round(time.time() - t0, 1)})
    loop = "" if latency is None else f", robot loop, observation {result['latency_applied']:g} s old"
    print(format_table(result, f"{args.policy} (beta={beta}) on {args.stream} cases {args.first_case}.."
                               f"{args.first_case + args.cases - 1}{loop}"))
    print(f"{time.time() - t0:.1f}s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.plots:
        from ..sim.render import save_png

        for n in args.humans:
            for off in args.plot_cases:
                k = args.first_case + off
                world = run_case(planner, episode_env(planner, n), k, args.stream, record=True)
                save_png(world, args.plots / f"{args.policy}_N{n}_case{k}.png")
        print(f"wrote figures to {args.plots}")
    return 0
