"""The model file a table names, on this machine: the path it gives, a file beside the table, or a bundled
file of ``l2b_nav/models`` with the sha256 the table names.

The package bundles six models (``l2b_sarl_beta0.1..0.4.pt``, ``sarl.pt``, ``l2b_sarl_beta0.2_paperworld.pt``).
Older experiments bundled more; :data:`RETIRED_MODELS` names them by sha256, so a report that needs one
(Fig. 5-6 re-run the models their tables name) says which file it is and where git history keeps it.
"""
from __future__ import annotations

from pathlib import Path

from .. import PACKAGE_DIR
from ..provenance import file_sha256, files_by_sha256

REPO_ROOT = PACKAGE_DIR.parent
MODELS_DIR = PACKAGE_DIR / "models"
#: the last commit whose l2b_nav/models holds the retired files
RETIRED_AT = "efec798"
#: sha256 -> file name of the models removed from l2b_nav/models after commit :data:`RETIRED_AT` (weights that
#: are still bundled under another name, as l2b_sarl_beta0.2_outcomes_prior0.5_seed1.pt is l2b_sarl_beta0.2.pt,
#: are not listed: they are found by sha256)
RETIRED_MODELS = {
    "9cc373c06f8c81a66c35cce56175f85f5c82546420c95b4de655d6d078cda2ab": "l2b_sarl_beta0.1_fast.pt",
    "fd2b002f6bce6e8c243f119ea4c66f437db2f8637e46de4f206e4901722a362c": "l2b_sarl_beta0.1_paperworld.pt",
    "a05c0e9436bd709501a9fc5fbd790fa8addde93c7fd5435fddd5ddd95ccb62c7": "l2b_sarl_beta0.1_pooled.pt",
    "d675fecef69e93d069148806b8a31598f79a340ce68c1978563f18af109ea652": "l2b_sarl_beta0.1_unpooled.pt",
    "3fa86b8c4b9e3a526065556381873d31b60bc6cb25bff2c5a83bd12d668c87bb": "l2b_sarl_beta0.2_fast.pt",
    "4e77eb9c45ce84d3c1e0e5e5c39369e50384308fb33471e1c4cfa3cebd87df6a": "l2b_sarl_beta0.2_handover_guarded.pt",
    "58f576aa95c9236603e69d049aaa6d0fee39fb58e49ecf9df7816fe9314a3ddb": "l2b_sarl_beta0.2_handover_guarded_reset.pt",
    "96c6c06fdb46ecd877dcfe5b48ddaff89ad4ce210bf105f2715d4b13dd792ef5": "l2b_sarl_beta0.2_handover_trusting.pt",
    "8e5471b772be8605e197bc94d03391a8849a3ef931ad629a4a70e79dbd8f3e4d": "l2b_sarl_beta0.2_mixpaper50.pt",
    "8ed3d096cd5c0563b910d42f56243945ff27eae65a8dbc209d4934b3cff415ec": "l2b_sarl_beta0.2_outcomes.pt",
    "f9ab96b354e8146c59689665447e0a7046ce9ca344b9390cb7bbc05d3111f3c4": "l2b_sarl_beta0.2_outcomes_prior0.5.pt",
    "cb902adac8bcd6c147f1abece7df30d3fa5eabf7555211b843a1fc86a11a9e3c": "l2b_sarl_beta0.2_outcomes_prior0.5_seed2.pt",
    "f8eaed616bede3caf97ce864a106197c809eebd14f22ed187f40247d8ec571c2": "l2b_sarl_beta0.2_packed.pt",
    "94175b11ec77f2a86f3fd2e0dc8e86c26e364876b953a12113cf4977168e20f8": "l2b_sarl_beta0.2_pooled.pt",
    "1809bd47f2e926758ed25831e0c53c02cd6a50360cf5e854516a4380f8f08a0d": "l2b_sarl_beta0.2_prior0.pt",
    "9a8cb64db7ec82a5665472a8dab7ebd3eb464033ecb9a1cb350f903e787edf1f": "l2b_sarl_beta0.2_trainprior0.5.pt",
    "aa45e4a4b8bf7e080c7cd3fbdb27d29ed71387976a22617788aebdc5df332778": "l2b_sarl_beta0.2_unpooled.pt",
    "c5113f1fecb891d2c7e6dbb8a39fec47bef2e1ea0137ff3b349c8b75c26f09ae": "l2b_sarl_beta0.3_fast.pt",
    "7feedf62dce489081f10a195727c8feead6ef30d755aedd17feb74f5d446fe7d": "l2b_sarl_beta0.3_pooled.pt",
    "775a3e123e5d7cfb41742ce237cf949e4f0d161c01f290cdcf588d65d385fab5": "l2b_sarl_beta0.4_fast.pt",
    "7304e09936697db1a6a6072cb778d72a528ee657178ab0dd6296dc51fa471af4": "l2b_sarl_beta0.4_outcomes_seed1.pt",
    "7d2c723c406a7e7501dde78b274867ae03551c0866ce32868740bb9563b9f699": "l2b_sarl_beta0.4_paperworld.pt",
    "1cf0b2c7a65977a29836f303eef777e290b3b95e44d041f1df31bcc24490385d": "l2b_sarl_beta0.4_pooled.pt",
    "ca6ae890850883d407f08feaf3bad4fb1c0c465c9fe28449a2d4e32676d8da72": "sarl_sweep.pt",
    "e014ea8e789347dd29434ab7ce5d37f35e59d059f7502aa768508dbe87c58907": "sarl_sweep_pooled.pt",
}


def model_candidates(model: str | None, base: Path) -> list[Path]:
    """Where the file a table names (``model``) may be here; ``base``: the folder of the table."""
    if not model:
        return []
    p = Path(model)
    # beside the table: a sweep run folder may keep its weights as <run>/model.pt, while its table names the path
    # the sweep wrote them to (runs/..., gone in a later session)
    out = [p, base / p, REPO_ROOT / p, base / p.name]
    if "l2b_nav/models/" in model:  # a bundled file, written on another checkout
        out.append(MODELS_DIR / p.name)
    return out


def locate_model(model: str | None, sha: str | None, base: Path) -> Path | None:
    """The model file named by a table, here: its path, else (by sha256) a bundled file, e.g. a sweep
    run installed by ``sweep --bundle`` after its folder is gone."""
    for cand in model_candidates(model, base):
        if cand.is_file() and (sha is None or file_sha256(cand) == sha):
            return cand.resolve()
    return files_by_sha256(MODELS_DIR).get(sha) if sha is not None else None


def missing_model(sha: str, source: str) -> str:
    """Why the model of the table ``source`` (sha256 ``sha``) is not here, and where to get it."""
    name = RETIRED_MODELS.get(sha)
    if name is None:
        return f"no file here has sha256 {sha} (the model of {source})"
    return (f"{name} (sha256 {sha}, the model of {source}) is no longer bundled; git history keeps it at commit "
            f"{RETIRED_AT}: git show {RETIRED_AT}:l2b_nav/models/{name} > l2b_nav/models/{name} (and its .json)")
