"""The expert library shipped in `hwm_zoo/experts/<name>/`.

Each expert folder holds `card.json` (the semantic card a planner reads; loads without torch and
before any weights exist, so planning works on a fresh install) and, once trained,
`policy.safetensors` + `policy.json` (the weights and their model card: observation parts, network
shape, env id, layout hash, training recipe, evaluation). `experts/manifest.json` records the
sha256 of every file; `load_expert` and `library_cards` refuse a file that does not match it.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable, Mapping
from importlib.resources import files
from pathlib import Path
from typing import Any

from hwm_agents.common.digest import CheckpointError, sha256_file
from hwm_agents.semantic.cards import ExpertCard

CARD_FILE = "card.json"
POLICY = "policy"
MANIFEST = "manifest.json"


class ExpertEnvChangedWarning(UserWarning):
    """The env's MJCF changed since the expert was trained: it still loads, but retrain it."""


def library_root() -> Path:
    """The shipped library's folder (`zoo/experts` in a checkout)."""
    return Path(str(files("hwm_zoo") / "experts"))


def library_cards(root: str | Path | None = None) -> tuple[ExpertCard, ...]:
    """The library's cards, one per `experts/<name>/card.json`, ordered by name, each checked
    against the manifest's sha256 (the cards steer the planner's weights and plans).

    A card whose name differs from its folder is refused: the folder name is how the rest of the
    zoo (checkpoints, manifest) refers to an expert.
    """
    root = Path(root) if root is not None else library_root()
    if not root.is_dir():
        raise FileNotFoundError(f"the expert library folder {root} is missing; reinstall hwm")
    cards = []
    for folder in sorted(root.iterdir(), key=lambda entry: entry.name):
        card_file = folder / CARD_FILE
        if not (folder.is_dir() and card_file.is_file()):
            continue
        _verify(root, f"{folder.name}/{CARD_FILE}")
        card = ExpertCard.from_json_file(str(card_file))
        if card.name != folder.name:
            raise ValueError(f"{card_file} names expert {card.name!r}; it must be {folder.name!r}")
        cards.append(card)
    if not cards:
        raise FileNotFoundError(f"no {CARD_FILE} under {root}; reinstall hwm")
    return tuple(cards)


def write_manifest(
    root: str | Path | None = None,
    experts: Iterable[str] | None = None,
    *,
    files: Iterable[str] | None = None,
) -> Path:
    """Rewrite `manifest.json` with the sha256 of the files of the expert folders `experts`
    (None: all of them), or only of `files` (paths under the library root, e.g.
    "stand/policy.json"). Every other file is first checked against the manifest, so that
    recording one change cannot bless a modified file elsewhere."""
    from hwm_agents.common.checkpoint import atomic_write_text

    root = Path(root) if root is not None else library_root()
    rewrite = None if experts is None else set(experts)
    only = None if files is None else set(files)
    names = library_files(root)

    def rewritten(name: str) -> bool:
        if only is not None:
            return name in only
        return rewrite is None or Path(name).parts[0] in rewrite

    kept = {n for n in names if not rewritten(n)}
    for name in sorted(kept):
        _verify(root, name)
    recorded = _recorded(root) if kept else {}
    entries = {n: recorded[n] if n in kept else sha256_file(root / n) for n in names}
    manifest = root / MANIFEST
    atomic_write_text(manifest, json.dumps({"sha256": entries}, indent=1, sort_keys=True) + "\n")
    return manifest


def _recorded(root: Path) -> dict[str, str]:
    """The manifest's sha256 by library file, refusing a manifest that is missing or malformed
    (an error naming it, not a bare JSON error: every expert is verified against it)."""
    manifest = root / MANIFEST
    if not manifest.is_file():
        raise CheckpointError(f"{manifest} is missing: the library's files cannot be verified")
    try:
        record = json.loads(manifest.read_text())
    except json.JSONDecodeError as err:
        raise CheckpointError(
            f"{manifest} is not valid JSON ({err}): restore it (git checkout)"
        ) from None
    recorded = record.get("sha256", {}) if isinstance(record, dict) else record
    if not isinstance(recorded, dict):
        raise CheckpointError(
            f"{manifest} must hold {{'sha256': {{file: digest}}}}, not {type(recorded).__name__}"
        )
    for name, digest in recorded.items():
        if not isinstance(digest, str):
            raise CheckpointError(f"{manifest}: the sha256 of {name} is {digest!r}, not a string")
    return recorded


def library_files(root: str | Path) -> list[str]:
    """Every file of the library's expert folders, as paths under `root`."""
    root = Path(root)
    return [
        str(p.relative_to(root))
        for p in sorted(root.glob("*/*"))
        if p.is_file() and not p.name.startswith(".")
    ]


def verify_files(root: str | Path, relatives: Iterable[str]) -> None:
    """Refuse unless every library file `relatives` (paths under `root`) has the sha256 the
    manifest records for it."""
    for relative in relatives:
        _verify(Path(root), relative)


def _verify(root: Path, relative: str) -> None:
    """Refuse library file `relative` unless the manifest lists it with its current sha256."""
    manifest = root / MANIFEST
    recorded = _recorded(root)
    if relative not in recorded:
        raise CheckpointError(
            f"{root / relative} is not listed in {manifest}; a new expert's files are recorded "
            f"with hwm_agents.experts.library.write_manifest(experts=[{Path(relative).parts[0]!r}])"
        )
    actual = sha256_file(root / relative)
    if actual != recorded[relative]:
        raise CheckpointError(
            f"{root / relative} has sha256 {actual[:16]}…, but {MANIFEST} records "
            f"{recorded[relative][:16]}…: the file was modified; restore it (git checkout), or "
            f"record a deliberate change with hwm_agents.experts.library.write_manifest("
            f"experts=[{Path(relative).parts[0]!r}])"
        )


def check_compatible(card: Mapping[str, Any], layout: Mapping[str, slice] | None = None) -> None:
    """Refuse an expert whose training env no longer has the layout it was trained on, or
    whose observation parts `layout` (the env it will run in) lacks or sizes differently."""
    from hwm_envs.registration import ENV_IDS, layout_hash, model_fingerprint

    name, env_id = card["name"], card["env_id"]
    if env_id not in ENV_IDS:
        raise ValueError(
            f"expert {name!r} was trained on {env_id}, which this hwm_envs does not "
            f"provide (it has {sorted(ENV_IDS)}): retrain it"
        )
    if layout_hash(env_id) != card["layout_hash"]:
        raise ValueError(
            f"expert {name!r} was trained on a different observation layout of "
            f"{env_id} than this hwm_envs has: retrain it"
        )
    if model_fingerprint(env_id) != card.get("model_fingerprint"):
        warnings.warn(
            f"expert {name!r}: the MJCF of {env_id} changed since it was trained; "
            "it may behave differently; retrain it",
            ExpertEnvChangedWarning,
            stacklevel=3,
        )
    if layout is not None:
        for part in card["obs_parts"]:
            size = card["part_sizes"][part]
            if part not in layout:
                raise ValueError(
                    f"expert {name!r} needs observation part {part!r}, which this "
                    f"env lacks (it has {sorted(layout)})"
                )
            have = layout[part].stop - layout[part].start
            if have != size:
                raise ValueError(
                    f"expert {name!r} needs part {part!r} of size {size}; "
                    f"this env's has size {have}"
                )


def has_weights(name: str, root: str | Path | None = None) -> bool:
    """Whether expert `name` has trained weights in the library."""
    root = Path(root) if root is not None else library_root()
    return (root / name / f"{POLICY}.json").is_file()


def expert_card(name: str, root: str | Path | None = None) -> dict[str, Any]:
    """Expert `name`'s model card (`policy.json`'s meta: env, network, training, the evaluation
    `hwm-zoo experts --record` wrote), checked against the manifest; no weights are read."""
    root = Path(root) if root is not None else library_root()
    _verify(root, f"{name}/{POLICY}.json")
    return json.loads((root / name / f"{POLICY}.json").read_text())["meta"]


def load_expert(
    name: str, *, layout: Mapping[str, slice] | None = None, root: str | Path | None = None
):
    """The frozen expert `name` from the library, verified (sha256) and checked against the env.

    `layout`: the `obs_layout` of the env it will run in, to check its parts exist there.
    Loading needs neither SB3 nor pickle.
    """
    from hwm_agents.common.checkpoint import load_checkpoint
    from hwm_agents.experts.policy import ExpertPolicy

    root = Path(root) if root is not None else library_root()
    folder = root / name
    if not (folder / CARD_FILE).is_file():
        known = sorted(p.name for p in root.iterdir() if (p / CARD_FILE).is_file())
        raise KeyError(f"no expert {name!r} in {root}; the library has {known}")
    if not (folder / f"{POLICY}.json").is_file():
        raise CheckpointError(
            f"expert {name!r} has no trained weights yet ({folder}/{POLICY}."
            f"json); train it with `hwm-zoo train-expert {name}`"
        )
    for file in (f"{POLICY}.json", f"{POLICY}.safetensors"):
        _verify(root, f"{name}/{file}")
    tensors, card = load_checkpoint(folder / POLICY)
    check_compatible(card, layout)
    return ExpertPolicy.from_tensors(name, tensors, card)


def load_library(
    names: Iterable[str] | None = None,
    *,
    layout: Mapping[str, slice] | None = None,
    root: str | Path | None = None,
) -> dict:
    """{name: ExpertPolicy} for `names` (default: every expert with trained weights)."""
    root = Path(root) if root is not None else library_root()
    if names is None:
        names = [p.name for p in sorted(root.iterdir()) if has_weights(p.name, root)]
    return {name: load_expert(name, layout=layout, root=root) for name in names}
