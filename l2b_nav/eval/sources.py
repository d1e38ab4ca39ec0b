"""The tables a paper report stands on: which eval / robustness JSON files are used, the model each names
(by sha256) and its training recipe; one :class:`Record` per model, world and stream.

A JSON file is used only when it names its model by sha256 (``model_sha256``, as eval writes it) or, for
files written before that key, when its table is exactly the test table the model file carries in its own
metadata (what ``train`` measured on that very file). Ablations (``--beep-override``, ``--query-env``),
baselines without a model and unverifiable files are listed as not used, with the reason. Models of
another training recipe than the report's are no further seeds of the same experiment and are left out.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..provenance import file_sha256
from ..sim.metrics import density_rows, selection_score
from .model_lookup import REPO_ROOT, locate_model, model_candidates

DENSITIES = ["5", "10", "15", "20"]
PAPER_WORLD = "paper"  # the world of the reproduction: the model's own environment, no --env-set


@dataclass
class Record:
    """One model's table in one world on one stream."""

    policy: str
    beta: float | None
    world: str
    stream: str
    rows: dict  # N -> row of the metrics summary (plus crowd cost where measured)
    sha: str
    source: str
    provenance: str
    seed: str
    commit: str | None = None
    model_path: Path | None = None  # a file on this machine with that sha256 (for trajectories)
    val_score: float | None = None  # the run's training validation score (the sweep's bundling rule)
    extra: dict = field(default_factory=dict)
    recipe: dict | None = None  # the training config without seed, beta, final table (None: unknown)


def label(rec_or_ep) -> str:
    """How a record or a trajectories.json episode is named on the page: ``L2B-SARL β=0.2`` or ``SARL``."""
    policy, beta = (rec_or_ep["policy"], rec_or_ep["beta"]) if isinstance(rec_or_ep, dict) else \
        (rec_or_ep.policy, rec_or_ep.beta)
    return "L2B-SARL" + (f" β={beta:g}" if beta is not None else "") if policy == "l2b_sarl" else "SARL"


def group(records: list[Record], policy: str, beta: float | None = None, world: str = PAPER_WORLD) -> list[Record]:
    return [r for r in records if r.policy == policy and r.world == world
            and (beta is None or (r.beta is not None and math.isclose(r.beta, beta)))]


def best(recs: list[Record]) -> Record | None:
    """The model a figure shows from a group: the best training validation score (the rule of
    ``sweep --bundle``, so the bundled model where its run is in the group), else the first; only
    models whose file is here."""
    here = [r for r in recs if r.model_path is not None]
    if not here:
        return None
    return max(here, key=lambda r: (r.val_score if r.val_score is not None else -1e9, -here.index(r)))


# -- provenance --------------------------------------------------------------------------------------------
def verify(data: dict, base: Path) -> tuple[str | None, str, Path | None]:
    """(sha256, how it is known, model file here) or (None, why not, None)."""
    if data.get("model_sha256"):
        sha = data["model_sha256"]
        return sha, "model_sha256 in the JSON", locate_model(data.get("model"), sha, base)
    for cand in model_candidates(data.get("model"), base):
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


# -- training recipes ----------------------------------------------------------------------------------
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


#: keys training gained after its first saved configs, with the value a config written before each key had (the
#: behaviour of the code of that time): a saved config without the key ran with that value
BEFORE_KEYS = {"value_bound": False, "td_value_bound": False, "env_mix": [], "response_tracking": False,
               "response_feature": False, "pack_humans": False, "response_pooling": 0.0, "val_from": 0.0,
               "beep_outcomes": False, "handover_from": "", "handover_answers": 2}


def recipe_of(config: dict | None, policy: str) -> dict | None:
    """The training recipe of a config: every key but :data:`NOT_RECIPE` (and, for SARL, :data:`BEEP_ONLY`),
    keys added to training later filled in with what a config that predates them did (:data:`BEFORE_KEYS`),
    so that a new default run and an old one of the same recipe are one."""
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


# -- reading the JSON --------------------------------------------------------------------------------------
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


def _from_sweep(src: Path, prefix: str) -> tuple[list[Record], list[tuple[str, str]]]:
    records, excluded = [], []
    index = json.loads((src / "sweep.json").read_text())
    for run in index.get("runs", []):
        # the score ``sweep --bundle`` ranks seeds by: the training validation the run chose its
        # checkpoint on (model.json), so a figure shows the bundled model of its beta
        val = run.get("training_validation")  # in every index since the sweep verb exists
        score = selection_score(val) if val and density_rows(val) else None
        for stage in ("test", "robustness"):
            path = src / run["dir"] / f"{stage}.json"
            name = prefix + str(path.relative_to(src))
            if not path.is_file():
                if stage == "test":
                    excluded.append((name, f"missing (run state: {run.get('state')})"))
                continue
            data = json.loads(path.read_text())
            data.setdefault("model_sha256", run.get("model_sha256"))  # the sweep hashed the file it evaluated
            recs, why = records_from_json(data, name, src / run["dir"], f"seed {run['seed']}", score,
                                          run.get("config"))
            records += recs
            if why:
                excluded.append((name, why))
    return records, excluded


def _from_files(paths: list[Path], base: Path, prefix: str) -> tuple[list[Record], list[tuple[str, str]]]:
    records, excluded = [], []
    for path in paths:
        name = prefix + path.name
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            excluded.append((name, f"not JSON ({exc})"))
            continue
        if not isinstance(data, dict) or not (density_rows(data) or "worlds" in data):
            excluded.append((name, "not an eval or robustness table"))
            continue
        recs, why = records_from_json(data, name, base)
        records += [r for r in recs if r.stream == "test"]
        if why or not any(r.stream == "test" for r in recs):
            excluded.append((name, why or "validation stream (model selection, not reporting)"))
    return records, excluded


def load_sources(srcs: list[Path]) -> tuple[list[Record], list[tuple[str, str]], str]:
    """(records, [(file, why not used)], kind of sources) of one or more sources, each a sweep folder (with
    ``sweep.json``), a folder of eval / robustness JSON or one such JSON file; several sources are read as one
    set of tables (file names then start with their source). Models of another recipe are left out."""
    records, excluded, kinds = [], [], []
    for src in srcs:
        prefix = f"{src}/" if len(srcs) > 1 else ""
        if not src.exists():
            raise ValueError(f"--paper {src} does not exist: give a sweep folder (with sweep.json), a folder of "
                             "eval JSON files (e.g. docs/eval) or an eval JSON file")
        if (src / "sweep.json").is_file():
            recs, why = _from_sweep(src, prefix)
            kinds.append("a sweep")
        elif src.is_dir():
            recs, why = _from_files(sorted(src.glob("*.json")), src, prefix)
            kinds.append("a folder of eval JSON")
        else:
            recs, why = _from_files([src], src.parent, f"{src.parent}/" if len(srcs) > 1 else "")
            kinds.append("an eval JSON file")
        records += recs
        excluded += why
    return one_recipe(_unique(records), excluded), excluded, " and ".join(kinds)


def load_source(src: Path) -> tuple[list[Record], list[tuple[str, str]], str]:
    """:func:`load_sources` of one source."""
    return load_sources([src])


def _unique(records: list[Record]) -> list[Record]:
    """One table per model and world: a robustness run's paper world repeats the eval table of the
    same model (the eval table is kept), and must not count as a second seed."""
    seen, out = set(), []
    for r in sorted(records, key=lambda r: "robustness_world" in r.extra):
        if (r.sha, r.world, r.stream) not in seen:
            seen.add((r.sha, r.world, r.stream))
            out.append(r)
    return out
