"""``python -m l2b_nav report --paper SRC``: the paper's results section rebuilt from evaluation JSON.

SRC is a sweep folder (``sweep.json`` of ``python -m l2b_nav sweep``) or a folder of JSON files
written by ``eval --json`` / ``robustness --json`` (``make report``: ``docs/eval``). The report goes
to ``--out`` (default ``docs/report/``): ``README.md`` with Table I beside the paper's numbers,
Fig. 4 (beep frequency and success against N, one line per beta, mean and spread over seeds),
Fig. 5 (L2B-SARL and SARL on the same test cases), Fig. 6 (a high-beep and a balanced episode),
the crowd's cost against beta, and each claim of Sec. V-B as reproduced / not reproduced /
reversed, computed from the data by the rules written in ``CLAIMS`` below.

Provenance: a JSON file is used only when it names its model by sha256 (``model_sha256``, as eval
writes it) or, for files written before that key, when its table is exactly the test table the
model file carries in its own metadata (what ``train`` measured on that very file). Ablations
(``--beep-override``, ``--query-env``), baselines without a model and unverifiable files are listed
as not used, with the reason. Trajectories (Fig. 5, 6) are re-run from the model file whose sha256
the table names, written to ``trajectories.json`` and drawn from that file.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import PACKAGE_DIR
from ..provenance import file_sha256, files_by_sha256
from .metrics import density_rows, selection_score, wilson
from .report import PAPER

REPO_ROOT = PACKAGE_DIR.parent
DENSITIES = ["5", "10", "15", "20"]
PAPER_WORLD = "paper"  # the world of the reproduction: the model's own environment, no --env-set
#: claim 10: a difference in mean crowd delay below this (s per episode) counts as none, significant or not
CROWD_DELAY_FLOOR = 0.05
#: two-sided 95 % Student t quantiles by degrees of freedom (intervals over seeds)
T95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
       12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042}
PAPER_MIN_L2B_SUCCESS = min(v[0] for v in PAPER["l2b_sarl"].values())  # 0.880: "high success" in the paper


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--paper", type=Path, default=None, metavar="SRC",
                   help="paper report from a sweep folder or a folder of eval/robustness JSON (make report: "
                        "docs/eval) into --out (default docs/report)")
    p.add_argument("--scan-cases", type=int, default=100,
                   help="--paper: N = 20 test cases run per model for Fig. 6 and its claim")
    p.add_argument("--search-cases", type=int, default=30,
                   help="--paper: test cases searched per N for the Fig. 5 pair")


# -- loading and provenance ------------------------------------------------------------------------
@dataclass
class Record:
    """One model's table in one world on one stream."""

    policy: str
    beta: float | None
    world: str
    stream: str
    rows: dict  # N -> row of eval.metrics.summarize (plus crowd cost where measured)
    sha: str
    source: str
    provenance: str
    seed: str
    commit: str | None = None
    model_path: Path | None = None  # a file on this machine with that sha256 (for trajectories)
    val_score: float | None = None  # the run's training validation score (the sweep's bundling rule)
    extra: dict = field(default_factory=dict)
    recipe: dict | None = None  # the training config without seed, beta, final table (None: unknown)


def _model_candidates(model: str | None, base: Path) -> list[Path]:
    if not model:
        return []
    p = Path(model)
    # beside the table: an exported sweep run keeps its weights as <run>/model.pt, while its table names the path
    # the sweep wrote them to (runs/..., gone in a later session)
    out = [p, base / p, REPO_ROOT / p, base / p.name]
    if "l2b_nav/models/" in model:  # a bundled file, written on another checkout
        out.append(REPO_ROOT / "l2b_nav" / "models" / p.name)
    return out


def locate_model(model: str | None, sha: str | None, base: Path) -> Path | None:
    """The model file named by a table, here: its path, else (by sha256) a bundled file, e.g. a sweep
    run installed by ``sweep --bundle`` after its folder is gone."""
    for cand in _model_candidates(model, base):
        if cand.is_file() and (sha is None or file_sha256(cand) == sha):
            return cand.resolve()
    return files_by_sha256(REPO_ROOT / "l2b_nav" / "models").get(sha) if sha is not None else None


def verify(data: dict, base: Path) -> tuple[str | None, str, Path | None]:
    """(sha256, how it is known, model file here) or (None, why not, None)."""
    if data.get("model_sha256"):
        sha = data["model_sha256"]
        return sha, "model_sha256 in the JSON", locate_model(data.get("model"), sha, base)
    for cand in _model_candidates(data.get("model"), base):
        meta_path = cand.with_suffix(".json")
        if not (cand.is_file() and meta_path.is_file()):
            continue
        meta = json.loads(meta_path.read_text())
        own = density_rows(meta.get("evaluation") or {})
        if (own and own == density_rows(data) and data.get("stream", "test") == "test"
                and data.get("first_case", 0) == 0
                and not data.get("env_set") and not data.get("beep_override")):
            return file_sha256(cand), "its table is the model file's own test table (model.json evaluation)", \
                cand.resolve()
    return None, ("names no model_sha256 and is not the model file's own test table: re-run the command that "
                  "wrote it (eval JSON now records model_sha256)"), None


def _seed_label(model_file: Path | None, sha: str | None) -> str:
    if model_file is not None and model_file.with_suffix(".json").is_file():
        seed = (json.loads(model_file.with_suffix(".json").read_text()).get("config") or {}).get("seed")
        if seed is not None:
            return f"seed {seed}"
    return f"model {sha[:8]}" if sha else "?"


# keys of a training config that do not make another recipe: the grid's own axes, the final table, val_from,
# which skips early validations without changing the trajectory (a run whose best validation comes after it
# selects the same checkpoint either way), and the bf16 switches, the precision of the same computation ("auto"
# picks it per CPU: bf16 only where it runs in hardware, train.native_bf16), so that one sweep spread over hosts
# of both kinds is one recipe
NOT_RECIPE = ("seed", "beta", "policy", "final_eval_cases", "final_eval_densities", "val_from", "bf16_acting",
              "bf16_learning")
# without beeps these change nothing a SARL robot sees or learns (no beep: no reaction, no response)
BEEP_ONLY = ("env_mix", "response_tracking", "response_feature", "compliance_prior", "response_pooling", "predict_beep",
             "beep_outcomes")


def recipe_of(config: dict | None, policy: str) -> dict | None:
    """The training recipe of a config: every key but :data:`NOT_RECIPE` (and, for SARL, :data:`BEEP_ONLY`),
    keys added to training later filled in with what a config that predates them did (``train.BEFORE_KEYS``,
    the values a resumed run keeps), so that a new default run and an old one of the same recipe are one."""
    from ..learn.train import BEFORE_KEYS

    if not config:
        return None
    skip = NOT_RECIPE + (BEEP_ONLY if policy == "sarl" else ())
    return {k: v for k, v in {**BEFORE_KEYS, **config}.items() if k not in skip}


def recipe_difference(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def _model_config(model_file: Path | None) -> dict | None:
    meta = model_file.with_suffix(".json") if model_file is not None else None
    return json.loads(meta.read_text()).get("config") if meta is not None and meta.is_file() else None


def report_recipes(records: list[Record]) -> dict[str, dict | None]:
    """Per policy, the recipe the report stands on: the bundled default model's (l2b_sarl beta 0.2, sarl)
    when a record has it, else the recipe of most records."""
    from ..learn.planner import bundled_model_path

    out = {}
    for policy in ("l2b_sarl", "sarl"):
        recs = [r for r in records if r.policy == policy and r.recipe is not None]
        if not recs:
            out[policy] = None
            continue
        bundled = recipe_of(_model_config(bundled_model_path(policy, 0.2 if policy == "l2b_sarl" else None)), policy)
        if bundled is not None and any(r.recipe == bundled for r in recs):
            out[policy] = bundled
        else:
            keys = [json.dumps(r.recipe, sort_keys=True) for r in recs]
            out[policy] = json.loads(max(set(keys), key=keys.count))
    return out


def one_recipe(records: list[Record], excluded: list[tuple[str, str]]) -> list[Record]:
    """Only the records of each policy's report recipe (:func:`report_recipes`): models of another
    recipe are no further seeds of the same experiment. The others go to ``excluded`` with the keys
    in which their recipe differs. A record whose config is not here (no model file or run config
    for its sha256) cannot be told apart and is kept."""
    want = report_recipes(records)
    kept, dropped = [], {}
    for r in records:
        target = want.get(r.policy)
        if r.recipe is not None and target is not None and r.recipe != target:
            dropped.setdefault(r.source, "another training recipe than the report's (differs in: "
                                         + ", ".join(recipe_difference(r.recipe, target)) + ")")
        else:
            kept.append(r)
    excluded += sorted(dropped.items())
    return kept


def _default_env() -> dict:
    from ..sim.config import EnvConfig

    env_yaml = REPO_ROOT / "config" / "env.yaml"
    return (EnvConfig.from_yaml(env_yaml) if env_yaml.is_file() else EnvConfig()).to_dict()


def records_from_json(data: dict, source: str, base: Path, seed: str | None = None,
                      val_score: float | None = None, config: dict | None = None) -> tuple[list[Record], str | None]:
    """Records of one eval or robustness JSON, or ([], why it is not used)."""
    policy = data.get("policy")
    if policy not in ("l2b_sarl", "sarl"):
        return [], f"policy {policy!r}: a baseline without a model file (the paper's Table I has no row for it)"
    if data.get("beep_override"):
        return [], f"an ablation (--beep-override {data['beep_override']})"
    if data.get("lookahead") == "query_env":
        return [], "an ablation (--query-env lookahead)"
    sha, how, model_file = verify(data, base)
    if sha is None:
        return [], how
    seed = seed or _seed_label(model_file, sha)
    config = config if config is not None else _model_config(model_file)
    common = dict(policy=policy, beta=data.get("beta") if policy == "l2b_sarl" else None, sha=sha, source=source,
                  provenance=how, seed=seed, commit=data.get("commit"), model_path=model_file, val_score=val_score,
                  recipe=recipe_of(config, policy))
    if "worlds" in data:  # robustness JSON: one record per world
        default = _default_env()
        out = []
        for name, w in data["worlds"].items():
            same = all(default.get(k) == v for k, v in (w.get("env_set") or {}).items())
            out.append(Record(world=PAPER_WORLD if same else name, stream=data.get("stream", "test"),
                              rows=density_rows(w), extra={"robustness_world": name}, **common))
        return out, None
    world = ",".join(sorted(data.get("env_set") or [])) or PAPER_WORLD
    return [Record(world=world, stream=data.get("stream") or "test", rows=density_rows(data), **common)], None


def load_source(src: Path) -> tuple[list[Record], list[tuple[str, str]], str]:
    """(records, [(file, why not used)], kind of source)."""
    if not src.exists():
        raise ValueError(f"--paper {src} does not exist: give a sweep folder (with sweep.json) or a folder of "
                         "eval JSON files (e.g. docs/eval)")
    records, excluded = [], []
    if (src / "sweep.json").is_file():
        index = json.loads((src / "sweep.json").read_text())
        for run in index.get("runs", []):
            # the score ``sweep --bundle`` ranks seeds by: the training validation the run chose its
            # checkpoint on (model.json), so a figure shows the bundled model of its beta
            val = run.get("training_validation")  # in every index since the sweep verb exists
            score = selection_score(val) if val and density_rows(val) else None
            for stage in ("test", "robustness"):
                path = src / run["dir"] / f"{stage}.json"
                if not path.is_file():
                    if stage == "test":
                        excluded.append((f"{run['dir']}/test.json", f"missing (run state: {run.get('state')})"))
                    continue
                data = json.loads(path.read_text())
                data.setdefault("model_sha256", run.get("model_sha256"))  # the sweep hashed the file it evaluated
                recs, why = records_from_json(data, str(path.relative_to(src)), src / run["dir"],
                                              f"seed {run['seed']}", score, run.get("config"))
                records += recs
                if why:
                    excluded.append((str(path.relative_to(src)), why))
        return one_recipe(_unique(records), excluded), excluded, "a sweep"
    if not src.is_dir():
        raise ValueError(f"--paper {src} is not a folder: give a sweep folder or a folder of eval JSON files")
    for path in sorted(src.glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            excluded.append((path.name, f"not JSON ({exc})"))
            continue
        if not isinstance(data, dict) or not (density_rows(data) or "worlds" in data):
            excluded.append((path.name, "not an eval or robustness table"))
            continue
        recs, why = records_from_json(data, path.name, src)
        records += [r for r in recs if r.stream == "test"]
        if why or not any(r.stream == "test" for r in recs):
            excluded.append((path.name, why or "validation stream (model selection, not reporting)"))
    return one_recipe(_unique(records), excluded), excluded, "a folder of eval JSON"


def _unique(records: list[Record]) -> list[Record]:
    """One table per model and world: a robustness run's paper world repeats the eval table of the
    same model (the eval table is kept), and must not count as a second seed."""
    seen, out = set(), []
    for r in sorted(records, key=lambda r: "robustness_world" in r.extra):
        if (r.sha, r.world, r.stream) not in seen:
            seen.add((r.sha, r.world, r.stream))
            out.append(r)
    return out


# -- statistics ---------------------------------------------------------------------------------------
def t95(df: int) -> float:
    keys = [k for k in T95 if k <= df]
    return T95[max(keys)] if keys else T95[1]


def group(records: list[Record], policy: str, beta: float | None = None, world: str = PAPER_WORLD) -> list[Record]:
    return [r for r in records if r.policy == policy and r.world == world
            and (beta is None or (r.beta is not None and math.isclose(r.beta, beta)))]


def stat(recs: list[Record], n: str, key: str) -> dict | None:
    """Mean over seeds of rows[n][key] with its spread; rates get a 95 % interval (Wilson for one
    seed, Student t over seeds otherwise)."""
    vals = [r.rows[n][key] for r in recs if n in r.rows and r.rows[n].get(key) is not None]
    if not vals:
        return None
    mean = float(np.mean(vals))
    out = {"mean": mean, "min": float(min(vals)), "max": float(max(vals)), "k": len(vals),
           "cases": sum(r.rows[n]["cases"] for r in recs if n in r.rows)}
    if len(vals) == 1 and key in ("success", "collision", "timeout"):
        out["ci"] = wilson(mean, out["cases"])
    elif len(vals) > 1:
        half = t95(len(vals) - 1) * float(np.std(vals, ddof=1)) / math.sqrt(len(vals))
        out["ci"] = [mean - half, mean + half]
        if key in ("success", "collision", "timeout"):  # a rate's interval stays inside [0, 1]
            out["ci"] = [max(0.0, out["ci"][0]), min(1.0, out["ci"][1])]
    return out


def _per_seed(recs: list[Record], ns: list[str], key: str) -> list[float]:
    """Each seed's mean of rows[n][key] over the densities ``ns`` (seeds lacking a row or its key are left out)."""
    return [float(np.mean([r.rows[n][key] for n in ns])) for r in recs
            if all(r.rows.get(n, {}).get(key) is not None for n in ns)]


def _welch(sa: list[float], sb: list[float]) -> tuple[float, float, str]:
    """(se of the difference of means, its 95 % critical value, the test's name): Welch's t over seeds."""
    va, vb = np.var(sa, ddof=1) / len(sa), np.var(sb, ddof=1) / len(sb)
    df = (va + vb) ** 2 / max(va ** 2 / (len(sa) - 1) + vb ** 2 / (len(sb) - 1), 1e-300)
    return math.sqrt(va + vb), t95(int(df)), f"Welch t over seeds ({len(sa)} vs {len(sb)})"


def _compare(a: list[Record], b: list[Record], ns: list[str], key: str, one_seed) -> dict:
    """Group a minus group b of the per-seed means of ``key`` over densities ``ns`` (``diff``, and the two means
    ``a`` and ``b``); significant at 95 %: Welch's t over seeds when both groups have >= 2 seeds, else
    ``one_seed(a, b)`` = (se, critical value, test name), or None where that cannot test (``significant`` None)."""
    sa, sb = _per_seed(a, ns, key), _per_seed(b, ns, key)
    if not sa or not sb:
        return {"diff": None}
    means = {"a": float(np.mean(sa)), "b": float(np.mean(sb))}
    diff = means["a"] - means["b"]
    tested = _welch(sa, sb) if len(sa) >= 2 and len(sb) >= 2 else one_seed(a, b)
    if tested is None:
        return {"diff": diff, **means, "se": None, "significant": None, "test": f"no {key}_ci95 in the rows"}
    se, crit, test = tested
    significant = abs(diff) > crit * se if se > 0 else diff != 0
    return {"diff": diff, **means, "se": se, "significant": bool(significant), "test": test}


def compare_rates(a: list[Record], b: list[Record], ns: list[str], key: str) -> dict:
    """Rate of ``key`` in group a minus group b over densities ``ns`` (:func:`_compare`); with fewer than 2 seeds
    a side, a two-proportion z test on the pooled cases."""
    def pooled(recs):
        hits = sum(r.rows[n][key] * r.rows[n]["cases"] for r in recs for n in ns if n in r.rows)
        cases = sum(r.rows[n]["cases"] for r in recs for n in ns if n in r.rows)
        return hits, cases

    def z_test(a, b):
        (ha, na), (hb, nb) = pooled(a), pooled(b)
        p = (ha + hb) / (na + nb)
        se = math.sqrt(max(p * (1 - p) * (1 / na + 1 / nb), 0.0))
        return se, 1.96, f"two-proportion z test ({na} vs {nb} episodes)"

    return _compare(a, b, ns, key, z_test)


def compare_means(a: list[Record], b: list[Record], ns: list[str], key: str) -> dict:
    """Mean of ``key`` (a per-episode mean such as ``crowd_delay``) in group a minus group b over densities ``ns``
    (:func:`_compare`); with fewer than 2 seeds a side, a z test with each row's standard error from its
    ``<key>_ci95`` (normal interval of the episodes); rows without one leave it untested."""
    def var_of_mean(recs):  # of the mean over seeds and densities, from each row's interval
        cis = [r.rows[n].get(f"{key}_ci95") for r in recs for n in ns if n in r.rows]
        if not cis or any(ci is None for ci in cis):
            return None
        return sum(((hi - lo) / (2 * 1.96)) ** 2 for lo, hi in cis) / len(cis) ** 2

    def z_test(a, b):
        va, vb = var_of_mean(a), var_of_mean(b)
        return None if va is None or vb is None else (math.sqrt(va + vb), 1.96, "z test from the rows' 95 % intervals")

    return _compare(a, b, ns, key, z_test)


def verdict(diff: float | None, significant: bool, expected_sign: int) -> str:
    if diff is None:
        return "not measured"
    if significant and np.sign(diff) == expected_sign:
        return "reproduced"
    if significant:
        return "reversed"
    return "not reproduced"


# -- trajectories ----------------------------------------------------------------------------------------
def _planner(rec: Record):
    from ..learn.planner import load_planner

    return load_planner(rec.policy, None, rec.model_path, num_threads=1)


def episode(rec: Record, planner, n: int, case: int, record: bool) -> dict:
    from .runner import episode_env, run_case

    world = run_case(planner, episode_env(planner, n), case, "test", record=record)
    m = world.metrics
    out = {"policy": rec.policy, "beta": rec.beta, "model_sha256": rec.sha, "seed": rec.seed, "stream": "test",
           "case": case, "N": n, "outcome": m.outcome, "time": round(m.time, 3), "steps": m.steps, "beeps": m.beeps,
           "beep_fraction": m.beeps / max(1, m.steps)}
    if record:
        out["env"] = world.cfg.to_dict()
        out["goal"] = [round(float(x), 3) for x in world.robot_goal]
        out["trajectory"] = [[round(float(t), 3), np.round(p, 3).tolist(), np.round(h, 3).tolist(), bool(b)]
                             for t, p, h, b in m.trajectory]
    return out


def pick_fig5(l2b: Record, sarl: Record, search: int) -> list[dict]:
    """Per N, the first test case that both policies finish successfully and in which L2B-SARL beeps
    at least once (case 0 when none of the first ``search`` qualifies)."""
    pl, ps = _planner(l2b), _planner(sarl)
    out = []
    for n in map(int, DENSITIES):
        chosen = 0
        for k in range(search):
            a = episode(l2b, pl, n, k, False)
            if a["outcome"] == "success" and a["beeps"] > 0 and episode(sarl, ps, n, k, False)["outcome"] == "success":
                chosen = k
                break
        out += [{**episode(l2b, pl, n, chosen, True), "figure": "fig5"},
                {**episode(sarl, ps, n, chosen, True), "figure": "fig5"}]
    return out


def scan_fig6(high: Record, balanced: Record, cases: int) -> tuple[list[dict], list[dict]]:
    """N = 20 test cases 0..cases-1 with the lowest-beta model and the beta = 0.2 model. (a) high APC:
    among the episodes of both models in the top quarter of beep fraction, the collision with the
    most beeps (the episode with the most beeps when none collided); (b) balanced: the beta = 0.2
    success with beeps whose beep fraction is nearest the median of those successes."""
    scan = []
    for rec in [high] + ([balanced] if balanced.sha != high.sha else []):
        planner = _planner(rec)
        scan += [{**episode(rec, planner, 20, k, False), "model": rec.source} for k in range(cases)]
    top = np.quantile([e["beep_fraction"] for e in scan], 0.75)
    hi = [e for e in scan if e["beep_fraction"] >= top]
    coll = [e for e in hi if e["outcome"] == "collision"]
    a = max(coll or hi, key=lambda e: e["beep_fraction"])
    ok = [e for e in scan if e["model_sha256"] == balanced.sha and e["outcome"] == "success" and e["beeps"] > 0]
    median = float(np.median([e["beep_fraction"] for e in ok])) if ok else 0.0
    b = min(ok, key=lambda e: abs(e["beep_fraction"] - median)) if ok else scan[-1]
    picked = []
    by_sha = {high.sha: high, balanced.sha: balanced}
    for tag, e, rec in (("fig6a", a, by_sha[a["model_sha256"]]), ("fig6b", b, balanced)):
        picked.append({**episode(rec, _planner(rec), 20, e["case"], True), "figure": tag})
    return picked, scan


class _Replay:
    """What sim.render.draw reads from a World, rebuilt from a trajectories.json episode."""

    def __init__(self, ep: dict):
        from types import SimpleNamespace

        from ..sim.config import EnvConfig

        self.cfg = EnvConfig.from_dict(ep["env"])
        self.robot_goal = np.array(ep["goal"])
        self.crowd = SimpleNamespace(n=ep["N"])
        traj = [(t, np.array(p), np.array(h).reshape(-1, 2), b) for t, p, h, b in ep["trajectory"]]
        self.metrics = SimpleNamespace(trajectory=traj, outcome=ep["outcome"], beeps=ep["beeps"])


def _label(rec_or_ep) -> str:
    policy, beta = (rec_or_ep["policy"], rec_or_ep["beta"]) if isinstance(rec_or_ep, dict) else \
        (rec_or_ep.policy, rec_or_ep.beta)
    return "L2B-SARL" + (f" β={beta:g}" if beta is not None else "") if policy == "l2b_sarl" else "SARL"


# -- figures ----------------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig4(records: list[Record], worlds: list[str], betas: list[float], out: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(len(worlds), 2, figsize=(9, 3.3 * len(worlds)), dpi=110, squeeze=False)
    xs = [int(n) for n in DENSITIES]
    for row, world in enumerate(worlds):
        for col, (key, label) in enumerate((("beep_frequency", "(a) path-clearing frequency [%]"),
                                            ("success", "(b) success rate [%]"))):
            ax = axes[row][col]
            for beta in betas:
                recs = group(records, "l2b_sarl", beta, world)
                stats = [stat(recs, n, key) for n in DENSITIES]
                if not any(stats):
                    continue
                x = [x for x, s in zip(xs, stats) if s]
                mean = [100 * s["mean"] for s in stats if s]
                line, = ax.plot(x, mean, marker="o", label=f"β={beta:g} ({len(recs)} seed{'s' * (len(recs) > 1)})")
                if len(recs) > 1:
                    ax.fill_between(x, [100 * s["min"] for s in stats if s], [100 * s["max"] for s in stats if s],
                                    color=line.get_color(), alpha=0.18, lw=0)
            ax.set_xticks(xs)
            ax.set_xlabel("number of pedestrians N")
            ax.set_title(f"{label}\nworld: {world}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    return _save(fig, out / "fig4_beta.png")


def draw_episodes(episodes: list[dict], ncols: int, path: Path, titles: list[str]) -> Path:
    from ..sim.render import draw

    plt = _plt()
    nrows = math.ceil(len(episodes) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 3.8 * nrows), dpi=100, squeeze=False)
    for ax, ep, title in zip(axes.flat, episodes, titles):
        draw(_Replay(ep), ax=ax, title=title)
        ax.set_xlabel("")
        ax.set_ylabel("")
    for ax in list(axes.flat)[len(episodes):]:
        ax.axis("off")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    """Lay out, write and close one figure."""
    plt = _plt()
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def crowd_cost_figure(records: list[Record], betas: list[float], out: Path) -> Path | None:
    keys = [("crowd_delay", "crowd delay (s per episode)"), ("human_overlaps", "human overlaps (per episode)"),
            ("reactions", "beep reactions (per episode)")]
    if not any(stat(group(records, "l2b_sarl", b), n, k) for b in betas for n in DENSITIES for k, _ in keys):
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.3), dpi=110)
    for ax, (key, label) in zip(axes, keys):
        for n in DENSITIES:
            pts = [(b, stat(group(records, "l2b_sarl", b), n, key)) for b in betas]
            pts = [(b, s) for b, s in pts if s]
            if not pts:
                continue
            ax.errorbar([b for b, _ in pts], [s["mean"] for _, s in pts],
                        yerr=[[s["mean"] - s["min"] for _, s in pts], [s["max"] - s["mean"] for _, s in pts]],
                        marker="o", capsize=3, label=f"N={n}")
        ax.set_xlabel("β")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, out / "crowd_cost.png")


# -- claims ---------------------------------------------------------------------------------------------
def _fmt(x, pct=False, digits=3):
    if x is None:
        return "-"
    return f"{100 * x:.1f} %" if pct else f"{x:.{digits}f}"


def claims(records: list[Record], betas: list[float], scan: list[dict]) -> list[dict]:
    """Each claim of Sec. V-B: the rule, the numbers, the verdict and the figure behind it."""
    l2b, sarl = group(records, "l2b_sarl", 0.2), group(records, "sarl")
    out = []

    def add(text, rule, result, figure):
        out.append({"claim": text, "rule": rule, **result, "figure": figure})

    def rate_claim(a, b, ns, key, sign):
        c = compare_rates(a, b, ns, key)
        if c["diff"] is None:
            return {"verdict": "not measured", "evidence": "-"}
        sig = "significant" if c["significant"] else "not significant"
        return {"verdict": verdict(c["diff"], c["significant"], sign),
                "evidence": f"difference {c['diff']:+.3f} ({c['test']}, {sig})"}

    # Table I
    lows = {n: stat(l2b, n, "success") for n in DENSITIES}
    if all(lows.values()):
        ok = all(s["mean"] >= PAPER_MIN_L2B_SUCCESS for s in lows.values())
        res = {"verdict": "reproduced" if ok else "not reproduced",
               "evidence": ", ".join(f"N={n}: {s['mean']:.3f}" for n, s in lows.items())}
    else:
        res = {"verdict": "not measured", "evidence": "no L2B-SARL β=0.2 test table"}
    add("L2B-SARL succeeds often regardless of N", f"success ≥ {PAPER_MIN_L2B_SUCCESS:.3f} (the paper's lowest) "
        "at every N", res, "Table I")
    add("SARL degrades as the crowd gets denser", "SARL success at N=5 minus N=20 > 0, significant",
        rate_claim([_only(r, "5") for r in sarl], [_only(r, "20", "5") for r in sarl], ["5"], "success", 1)
        if sarl else {"verdict": "not measured", "evidence": "no SARL test table"}, "Table I")
    add("SARL times out in crowds; L2B-SARL's timeout rate is extremely low", "timeout rate of SARL minus L2B-SARL "
        "over N=15, 20 > 0, significant", rate_claim(sarl, l2b, ["15", "20"], "timeout", 1), "Table I")
    c = compare_rates(l2b, sarl, DENSITIES, "collision")
    if c["diff"] is None:
        res = {"verdict": "not measured", "evidence": "-"}
    else:
        v = verdict(c["diff"], c["significant"], 1)
        if v == "reproduced" and c["diff"] > 0.05:
            v = "not reproduced"
        res = {"verdict": v, "evidence": f"difference {c['diff']:+.3f} ({c['test']}, "
                                         f"{'significant' if c['significant'] else 'not significant'})"}
    add("…at the cost of a small increase of collisions", "collision rate of L2B-SARL minus SARL over all N in "
        "(0, 0.05], significant (fewer collisions, significant: reversed)", res, "Table I")
    times = [(stat(l2b, n, "time"), stat(sarl, n, "time")) for n in DENSITIES]
    if all(a and b for a, b in times):
        ta, tb = np.mean([a["mean"] for a, _ in times]), np.mean([b["mean"] for _, b in times])
        rel = (ta - tb) / tb
        res = {"verdict": "reproduced" if abs(rel) <= 0.10 else "not reproduced",
               "evidence": f"mean time {ta:.2f} s vs SARL {tb:.2f} s ({100 * rel:+.1f} %)"}
    else:
        res = {"verdict": "not measured", "evidence": "-"}
    add("Navigation time of successful episodes is comparable", "mean time over N of L2B-SARL within ± 10 % of "
        "SARL's", res, "Table I")
    # Fig. 4
    shapes = []
    for beta in betas:
        f = [stat(group(records, "l2b_sarl", beta), n, "beep_frequency") for n in DENSITIES]
        if all(f):
            m = [s["mean"] for s in f]
            shapes.append((beta, m[0] < m[1] < m[2] and m[3] < m[2], m[3] > m[2]))
    if shapes:
        ok = all(s[1] for s in shapes)
        v = "reproduced" if ok else ("reversed" if all(s[2] for s in shapes) else "not reproduced")
        res = {"verdict": v, "evidence": "; ".join(f"β={b:g}: {'yes' if s else 'no'}" for b, s, _ in shapes)}
    else:
        res = {"verdict": "not measured", "evidence": "-"}
    add("Beep frequency is not monotonic in N: it rises from N=5 to 15 and is lower at N=20, for every β",
        "mean over seeds f(5) < f(10) < f(15) and f(20) < f(15) for every β (f(20) > f(15) for every β: reversed)",
        res, "Fig. 4a")
    mins = [stat(group(records, "l2b_sarl", b), n, "success") for b in betas for n in DENSITIES]
    mins = [s["mean"] for s in mins if s]
    add("Success stays high for every β", f"mean success ≥ {PAPER_MIN_L2B_SUCCESS:.3f} for every β and N",
        {"verdict": ("reproduced" if min(mins) >= PAPER_MIN_L2B_SUCCESS else "not reproduced") if mins
         else "not measured", "evidence": f"lowest {min(mins):.3f}" if mins else "-"}, "Fig. 4b")
    if len(betas) >= 2:
        lo, hi = group(records, "l2b_sarl", min(betas)), group(records, "l2b_sarl", max(betas))
        pair = f"β={min(betas):g} minus β={max(betas):g}"
        add("At N=15, success increases as β becomes lower", f"success {pair} at N=15 > 0, significant",
            rate_claim(lo, hi, ["15"], "success", 1), "Fig. 4b")
        add("At N=20, success decreases as β becomes lower", f"success {pair} at N=20 < 0, significant",
            rate_claim(lo, hi, ["20"], "success", -1), "Fig. 4b")
        c = compare_means(lo, hi, DENSITIES, "crowd_delay")
        if c["diff"] is None:
            res = {"verdict": "not measured", "evidence": "no crowd_delay in these eval JSON files"}
        else:
            v = verdict(c["diff"], bool(c["significant"]), 1)
            if abs(c["diff"]) < CROWD_DELAY_FLOOR:  # a difference this small is no harm to anyone's walk
                v = "not reproduced"
            elif c["significant"] is None:  # no spread to test it against
                v = "not measured"
            tested = ("untested" if c["significant"] is None
                      else "significant" if c["significant"] else "not significant")
            res = {"verdict": v, "evidence": f"crowd delay {c['a']:.2f} vs {c['b']:.2f} s per episode, difference "
                                             f"{c['diff']:+.3f} s ({c['test']}, {tested})"}
        add("Frequent path clearing harms the crowd flow (Sec. III)", f"mean crowd delay over N, {pair}, higher by "
            f"at least {CROWD_DELAY_FLOOR:g} s per episode, significant (as much lower, significant: reversed)",
            res, "crowd cost")
    # Fig. 5
    path = [(stat(sarl, n, "path_length"), stat(l2b, n, "path_length")) for n in ("15", "20")]
    if all(a and b for a, b in path):
        pa, pb = np.mean([a["mean"] for a, _ in path]), np.mean([b["mean"] for _, b in path])
        rel = (pa - pb) / pb
        v = "reproduced" if rel > 0.05 else ("reversed" if rel < -0.05 else "not reproduced")
        res = {"verdict": v, "evidence": f"mean path length at N=15, 20: SARL {pa:.2f} m, L2B-SARL {pb:.2f} m "
                                         f"({100 * rel:+.1f} %)"}
    else:
        res = {"verdict": "not measured", "evidence": "-"}
    add("SARL's paths are roundabout in crowds (N=15, 20), L2B-SARL goes through", "SARL's mean path length of "
        "successful episodes more than 5 % longer (5 % shorter: reversed)", res, "Fig. 5")
    # Fig. 6
    if scan:
        fr = np.array([e["beep_fraction"] for e in scan])
        top = fr >= np.quantile(fr, 0.75)
        coll = np.array([e["outcome"] == "collision" for e in scan])
        ca, na, cb, nb = int(coll[top].sum()), int(top.sum()), int(coll[~top].sum()), int((~top).sum())
        if na and nb:
            p = (ca + cb) / (na + nb)
            se = math.sqrt(p * (1 - p) * (1 / na + 1 / nb))
            diff = ca / na - cb / nb
            sig = se > 0 and abs(diff) > 1.96 * se
            res = {"verdict": verdict(diff, sig, 1),
                   "evidence": f"collisions {ca}/{na} in the top quarter of beep fraction vs {cb}/{nb} in the rest "
                               f"({'significant' if sig else 'not significant'}, two-proportion z test)"}
        else:
            res = {"verdict": "not measured", "evidence": "-"}
        add("Too much path clearing ends in collisions", "collision rate of the N=20 scan episodes in the top quarter "
            "of beep fraction minus the rest > 0, significant", res, "Fig. 6")
    return out


def _only(rec: Record, n: str, as_n: str | None = None) -> Record:
    """``rec`` with only density n (renamed as_n): compares one density of a group with another."""
    return Record(**{**rec.__dict__, "rows": {as_n or n: rec.rows[n]} if n in rec.rows else {}})


# -- the page ----------------------------------------------------------------------------------------------
def table_one(records: list[Record]) -> str:
    lines = ["| method | N | success (95 % CI) | collision (95 % CI) | timeout (95 % CI) | time (s) | beep % | "
             "models × cases | paper S / C / T / time |", "|---|---|---|---|---|---|---|---|---|"]
    for policy, beta in (("l2b_sarl", 0.2), ("sarl", None)):
        recs = group(records, policy, beta)
        for n in sorted(DENSITIES, key=int, reverse=True):
            s = {k: stat(recs, n, k) for k in ("success", "collision", "timeout", "time", "beep_frequency")}
            if not s["success"]:
                continue

            def cell(x):
                ci = x.get("ci")
                return f"{x['mean']:.3f} ({ci[0]:.3f}–{ci[1]:.3f})" if ci else f"{x['mean']:.3f}"
            paper = " / ".join(f"{v:g}" for v in PAPER[policy][n])
            t = f"{s['time']['mean']:.2f}" if s["time"] else "-"
            lines.append(f"| {_label(recs[0])} | {n} | {cell(s['success'])} | {cell(s['collision'])} | "
                         f"{cell(s['timeout'])} | {t} | {100 * s['beep_frequency']['mean']:.1f} | "
                         f"{len(recs)} × {s['success']['cases'] // len(recs)} | {paper} |")
    return "\n".join(lines)


def fig4_table(records: list[Record], betas: list[float], world: str) -> str:
    lines = ["| β | seeds | " + " | ".join(f"N={n}: beep % / success" for n in DENSITIES) + " |",
             "|---|---|" + "---|" * len(DENSITIES)]
    for beta in betas:
        recs = group(records, "l2b_sarl", beta, world)
        if not recs:
            continue
        cells = []
        for n in DENSITIES:
            f, s = stat(recs, n, "beep_frequency"), stat(recs, n, "success")
            cells.append(f"{100 * f['mean']:.1f} / {s['mean']:.3f}" + (f" ({s['min']:.3f}–{s['max']:.3f})"
                                                                       if s["k"] > 1 else "") if f and s else "-")
        lines.append(f"| {beta:g} | {len(recs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def best(recs: list[Record]) -> Record | None:
    """The model a figure shows from a group: the best training validation score (the rule of
    ``sweep --bundle``, so the bundled model where its run is in the group), else the first; only
    models whose file is here."""
    here = [r for r in recs if r.model_path is not None]
    if not here:
        return None
    return max(here, key=lambda r: (r.val_score if r.val_score is not None else -1e9, -here.index(r)))


def main(args: argparse.Namespace) -> int:
    t0 = time.time()
    src = args.paper
    out = args.out or REPO_ROOT / "docs" / "report"
    for name in ("scan_cases", "search_cases"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} {getattr(args, name)} is invalid: expected an integer >= 1")
    records, excluded, kind = load_source(src)
    if not records:
        raise ValueError(f"--paper {src}: no usable test table ({len(excluded)} files not used: "
                         f"{'; '.join(f'{f}: {w}' for f, w in excluded[:3])})")
    out.mkdir(parents=True, exist_ok=True)
    betas = sorted({r.beta for r in records if r.policy == "l2b_sarl" and r.beta is not None})
    worlds = [PAPER_WORLD] + sorted({r.world for r in records} - {PAPER_WORLD})
    figures = {"fig4": fig4(records, worlds, betas, out)}
    notes, episodes, scan = [], [], []
    l2b, sarl = best(group(records, "l2b_sarl", 0.2)), best(group(records, "sarl"))
    if l2b and sarl:
        episodes += pick_fig5(l2b, sarl, args.search_cases)
    else:
        notes.append("Fig. 5 needs the model files of L2B-SARL β=0.2 and SARL with the sha256 their tables name; "
                     "not found here.")
    high = best(group(records, "l2b_sarl", betas[0])) if betas else None
    if high and l2b:
        picked, scan = scan_fig6(high, l2b, args.scan_cases)
        episodes += picked
    else:
        notes.append("Fig. 6 needs the lowest-β and the β=0.2 L2B-SARL model files; not found here.")
    from ..provenance import git_commit

    traj = {"format": 1, "written_by": "python -m l2b_nav report --paper", "commit": git_commit(),
            "rules": {"fig5": " ".join(pick_fig5.__doc__.split()).replace("``search``", str(args.search_cases)),
                      "fig6": " ".join(scan_fig6.__doc__.split()).replace("cases-1", str(args.scan_cases - 1))},
            "episodes": episodes, "scan": scan}
    (out / "trajectories.json").write_text(json.dumps(traj) + "\n")
    traj = json.loads((out / "trajectories.json").read_text())  # the figures are drawn from the file
    f5 = [e for e in traj["episodes"] if e["figure"] == "fig5"]
    if f5:
        order = [e for e in f5 if e["policy"] == "l2b_sarl"] + [e for e in f5 if e["policy"] == "sarl"]
        figures["fig5"] = draw_episodes(order, 4, out / "fig5_trajectories.png",
                                        [f"{_label(e)} N={e['N']} case {e['case']}\n{e['outcome']} "
                                         f"{e['time']:.2f} s, {e['beeps']} beeps" for e in order])
    f6 = [e for e in traj["episodes"] if e["figure"] in ("fig6a", "fig6b")]
    if f6:
        figures["fig6"] = draw_episodes(f6, 2, out / "fig6_apc.png",
                                        [f"{tag}: {_label(e)} N=20 case {e['case']}, {e['outcome']}\n"
                                         f"beeps on {100 * e['beep_fraction']:.0f} % of {e['steps']} steps"
                                         for tag, e in zip(("(a) high APC", "(b) balanced"), f6)])
    cost = crowd_cost_figure(records, betas, out)
    if cost:
        figures["crowd"] = cost
    found = claims(records, betas, traj["scan"])
    text = page(records, excluded, kind, src, betas, worlds, figures, found, traj, notes, time.time() - t0)
    (out / "README.md").write_text(text)
    (out / "claims.json").write_text(json.dumps(found, indent=2) + "\n")
    for p in [out / "README.md", out / "claims.json", out / "trajectories.json", *figures.values()]:
        print(f"wrote {p}")
    print(f"{time.time() - t0:.1f}s")
    return 0


def page(records, excluded, kind, src, betas, worlds, figures, found, traj, notes, seconds) -> str:
    from ..provenance import git_commit

    prov = {"commit": git_commit()}
    lines = ["# L2B reproduction report", "",
             f"Written by `python -m l2b_nav report --paper {src}` from {kind} (commit {prov['commit']}, "
             f"{seconds:.0f} s). Every number below comes from the JSON files listed under *Sources*, each naming "
             "its model by sha256; trajectories are in `trajectories.json`, the claims in `claims.json`.", ""]
    lines += ["## Claims of the paper (Sec. V-B) against these data", "",
              "| # | claim | rule | ours | verdict | figure |", "|---|---|---|---|---|---|"]
    for i, c in enumerate(found, 1):
        lines.append(f"| {i} | {c['claim']} | {c['rule']} | {c['evidence']} | **{c['verdict']}** | {c['figure']} |")
    lines += ["", "## Table I (test cases)", "",
              "Rates with a 95 % interval: Wilson for one model, Student t over models (seeds) otherwise. Paper: "
              "Table I of Nishimura & Yonetani (IROS 2020).", "", table_one(records), ""]
    lines += ["## Fig. 4: effect of β", "", "Mean over seeds; the band is the range over seeds (several seeds only).",
              "", "![Fig. 4](fig4_beta.png)", ""]
    for world in worlds:
        lines += [f"World **{world}**:", "", fig4_table(records, betas, world), ""]
    counts = {b: len(group(records, "l2b_sarl", b)) for b in betas}
    if any(k < 4 for k in counts.values()):
        lines += [f"Seeds per β here: {', '.join(f'β={b:g}: {k}' for b, k in counts.items())} (the issue asks "
                  "for ≥ 4: run `python -m l2b_nav sweep` and `report --paper SWEEP_DIR`).", ""]
    lines += ["## Fig. 5: L2B-SARL and SARL on the same test cases", ""]
    if "fig5" in figures:
        lines += [f"Rule: {traj['rules']['fig5']} Beeps are drawn as circles of radius r_b.", "",
                  "![Fig. 5](fig5_trajectories.png)", ""]
    lines += ["## Fig. 6: a high-beep and a balanced episode (N = 20)", ""]
    if "fig6" in figures:
        lines += [f"Rule: {traj['rules']['fig6']}", "", "![Fig. 6](fig6_apc.png)", ""]
    lines += ["## The crowd's cost against β", ""]
    if "crowd" in figures:
        lines += ["Mean over seeds, bars the range over seeds.", "", "![crowd cost](crowd_cost.png)", ""]
    else:
        lines += ["Not measured: these eval JSON files have no `crowd_delay`, `human_overlaps` or `reactions` "
                  "(eval writes them from the crowd-cost commit on; re-run the evaluations).", ""]
    lines += [f"- {n}" for n in notes] + ([""] if notes else [])
    lines += ["## Sources", "", "| file | method | world | seed | model sha256 | commit | how the model is known |",
              "|---|---|---|---|---|---|---|"]
    seen = set()
    for r in records:
        if (r.source, r.world) in seen:
            continue
        seen.add((r.source, r.world))
        lines.append(f"| {r.source} | {_label(r)} | {r.world} | {r.seed} | `{r.sha}` | {r.commit or '-'} | "
                     f"{r.provenance} |")
    if excluded:
        lines += ["", "Not used:", "", "| file | why |", "|---|---|"] + [f"| {f} | {w} |" for f, w in excluded]
    return "\n".join(lines) + "\n"
