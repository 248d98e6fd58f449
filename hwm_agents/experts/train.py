"""Train an expert with SB3 PPO from its YAML recipe, resumably, and publish it to the library.

    hwm-zoo train-expert stand [--steps N] [--resume]

A run lives in `runs/experts/<name>/`: `train_state.*` (policy, optimizer, observation and
return statistics, step counter — our checkpoint format, no pickle), `curve.csv` (unshaped
evaluation after every chunk), and `best.*` (the best evaluated policy in the library's format).
When the run reaches its step budget the best policy is published to the library folder with its
model card, and the manifest is rewritten — unless the library's policy scored higher on the same
training evaluation, or was judged on another one (`force=True` replaces it anyway), so that a
trial run cannot replace a shipped expert with a worse one. Resuming restores weights, optimizer
and statistics; the env and sampling RNG streams restart, so a resumed run is not bit-identical to
an unbroken one.
"""

from __future__ import annotations

import csv
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import hwm_envs
from hwm_agents.common.checkpoint import (
    checkpoint_exists,
    load_checkpoint,
    load_optimizer_state,
    optimizer_state,
    run_lock,
    save_checkpoint,
    sha256_file,
)
from hwm_agents.common.config import ConfigError, load_config, to_dict
from hwm_agents.common.evaluation import EvalResult, run_episodes
from hwm_agents.common.logging import truncate_log
from hwm_agents.common.normalization import load_normalizer_state, normalizer_state
from hwm_agents.common.provenance import provenance
from hwm_agents.experts.library import POLICY, library_root, write_manifest
from hwm_agents.experts.policy import ExpertPolicy
from hwm_agents.experts.shaping import (
    START_MAX_STEPS,
    MixedGoals,
    ScaledActions,
    Shaping,
    Stage,
    StartAfter,
)
from hwm_envs.registration import layout_hash, model_fingerprint, obs_layout_of

OBS_CLIP = 10.0
EVAL_SEED = 10_000
CURVE_FIELDS = (
    "steps",
    "wall_s",
    "train_ep_len",
    "train_ep_return",
    "eval_return",
    "eval_return_std",
    "eval_len",
    "eval_success",
)


@dataclass(frozen=True)
class ExpertRecipe:
    """How one expert is trained (`zoo/experts/<name>/train.yaml`)."""

    env_id: str
    steps: int = 3_000_000
    envs: int = 8
    action_scale: float = 0.3
    alive_bonus: float = 1.0
    posture_penalty: float = 0.05
    min_pelvis: float = 0.6
    distance_penalty: float = 0.0
    handle_goal_fraction: float = 0.0
    n_steps: int = 512
    batch_size: int = 1024
    epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0
    hidden: tuple[int, ...] = (256, 256)
    normalize_reward: bool = True
    chunk_steps: int = 200_000
    eval_episodes: int = 5
    seed: int = 0
    init_from: str | None = None  # a library expert whose policy and obs statistics start it
    # this env's observation part -> the init_from expert's part it reads in its place
    # (press: {handle_rel: goal_rel}); parts of the same name map by themselves
    init_parts: dict[str, str] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)  # gym.make kwargs: reward weights
    # episodes (training and evaluation) start where library experts hand over in a plan, in
    # turn: [{expert: walk, until: near_handle}, {expert: press, until: door_ajar, max_steps:
    # 300}] (shaping.StartAfter); start_fraction of them (the rest start from the reset pose)
    start_after: tuple[dict[str, Any], ...] = ()
    start_fraction: float = 1.0

    def __post_init__(self) -> None:
        if self.env_id not in hwm_envs.ENV_IDS:
            raise ValueError(
                f"env_id {self.env_id!r} is not an HWM env: {sorted(hwm_envs.ENV_IDS)}"
            )
        for key in (
            "steps",
            "envs",
            "n_steps",
            "batch_size",
            "epochs",
            "chunk_steps",
            "eval_episodes",
        ):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} must be >= 1, got {getattr(self, key)}")
        for stage in self.start_after:
            keys = set(stage)
            if not {"expert", "until"} <= keys <= {"expert", "until", "max_steps"}:
                raise ValueError(
                    "each start_after stage needs keys expert and until (and optionally "
                    f"max_steps), got {sorted(keys)}"
                )
        if not 0.0 < self.start_fraction <= 1.0:
            raise ValueError(f"start_fraction must lie in (0, 1], got {self.start_fraction}")


def recipe_path(name: str) -> Path:
    return library_root() / name / "train.yaml"


def make_task_env(recipe: ExpertRecipe) -> gym.Env:
    """The recipe's env with its reward weights and, with `start_after`, its chained start: the
    unshaped task the expert is evaluated on in training."""
    env = gym.make(recipe.env_id, **recipe.env_kwargs)
    if recipe.start_after:
        from hwm_agents.experts.library import load_expert

        layout = env.unwrapped.obs_layout
        stages = [
            Stage(
                load_expert(stage["expert"], layout=layout),
                stage["until"],
                stage.get("max_steps", START_MAX_STEPS),
            )
            for stage in recipe.start_after
        ]
        env = StartAfter(env, stages, recipe.start_fraction)
    return env


def make_training_env(recipe: ExpertRecipe, shaped: bool = True) -> gym.Env:
    env = make_task_env(recipe)
    if recipe.handle_goal_fraction:
        env = MixedGoals(env, recipe.handle_goal_fraction)
    env = ScaledActions(env, recipe.action_scale)
    if shaped:
        env = Shaping(
            env,
            alive=recipe.alive_bonus,
            posture=recipe.posture_penalty,
            min_pelvis=recipe.min_pelvis,
            distance=recipe.distance_penalty,
        )
    return env


class _Thunk:
    """Picklable env factory for SubprocVecEnv."""

    def __init__(self, recipe: ExpertRecipe) -> None:
        self.recipe = recipe

    def __call__(self) -> gym.Env:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        return make_training_env(self.recipe)


def input_columns(
    expert: ExpertPolicy, layout: dict[str, tuple[int, int]], init_parts: dict[str, str]
) -> tuple[np.ndarray, np.ndarray]:
    """Where each of `expert`'s input values sits in an env observation of `layout`: (env
    columns, expert columns). An env part reads the expert part `init_parts` names for it, or
    the part of its own name; an expert part that no env part feeds is an error."""
    starts = np.cumsum([0, *(expert.part_sizes[p] for p in expert.obs_parts)])
    source = {p: (int(starts[i]), int(starts[i + 1])) for i, p in enumerate(expert.obs_parts)}
    unknown = sorted(set(init_parts) - set(layout))
    if unknown:
        raise ValueError(f"init_parts names {unknown}, not parts of this env ({sorted(layout)})")
    env_cols, expert_cols, fed = [], [], set()
    for part, (start, stop) in layout.items():
        src = init_parts.get(part, part)
        if src not in source:
            continue
        a, b = source[src]
        if b - a != stop - start:
            raise ValueError(
                f"init_parts: env part {part!r} has {stop - start} values, "
                f"the expert's {src!r} {b - a}"
            )
        env_cols.extend(range(start, stop))
        expert_cols.extend(range(a, b))
        fed.add(src)
    missing = [p for p in expert.obs_parts if p not in fed]
    if missing:
        raise ValueError(
            f"expert {expert.name!r} reads {missing}, which no part of this env feeds "
            f"(map one with init_parts, e.g. {{handle_rel: goal_rel}})"
        )
    return np.asarray(env_cols), np.asarray(expert_cols)


def warm_start(model: Any, venv: Any, recipe: ExpertRecipe) -> None:
    """Start PPO's policy from library expert `recipe.init_from` (a curriculum: run from walk).

    The mean network, log-std and observation statistics are copied; the value network starts
    fresh (the reward differs). The output layer is rescaled by the ratio of the action scales,
    so the warm-started policy acts as the expert did wherever its output is unclipped. On an
    env with more observation parts than the expert reads (press from reach: the door's state),
    the extra inputs start with zero weights and unit statistics, so the first policy is the
    expert's exactly and learns to use them.
    """
    from hwm_agents.experts.library import load_expert

    expert = load_expert(recipe.init_from)
    linears = [m for m in model.policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    targets = [*linears, model.policy.action_net]
    ours = [tuple(m.weight.shape) for m in targets]
    theirs = [tuple(w.shape) for w, _ in expert.layers]
    if ours[1:] != theirs[1:] or ours[0][0] != theirs[0][0]:
        raise ValueError(
            f"init_from={recipe.init_from!r}: its network {theirs} does not match this "
            f"recipe's {ours} (beyond the input width)"
        )
    env_cols, expert_cols = input_columns(
        expert, obs_layout_of(recipe.env_id), dict(recipe.init_parts)
    )
    obs_dim = venv.observation_space.shape[0]
    ratio = expert.action_scale / recipe.action_scale
    with torch.no_grad():
        for i, (module, (w, b)) in enumerate(zip(targets, expert.layers, strict=True)):
            last = i == len(targets) - 1
            if i == 0:
                first = torch.zeros(w.shape[0], obs_dim)
                first[:, env_cols] = w[:, expert_cols]
                w = first
            module.weight.copy_(w * ratio if last else w)
            module.bias.copy_(b * ratio if last else b)
        model.policy.log_std.copy_(expert.log_std + float(np.log(ratio)))
    mean, var = np.zeros(obs_dim), np.ones(obs_dim)
    mean[env_cols] = expert.obs_mean.numpy()[expert_cols]
    var[env_cols] = expert.obs_var.numpy()[expert_cols]
    venv.obs_rms.mean, venv.obs_rms.var = mean, var
    venv.obs_rms.count = 1e5  # trusted statistics: adapt slowly to the new task's states


def export_policy(model: Any, venv: Any, name: str, recipe: ExpertRecipe) -> ExpertPolicy:
    """The SB3 model's Gaussian policy and observation statistics as an `ExpertPolicy`."""
    policy = model.policy
    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    layers = [
        (m.weight.detach().clone(), m.bias.detach().clone()) for m in (*linears, policy.action_net)
    ]
    layout = obs_layout_of(recipe.env_id)
    card = _model_card(name, recipe, layout)
    return ExpertPolicy(
        name,
        card["obs_parts"],
        card["part_sizes"],
        layers,
        policy.log_std.detach().clone(),
        torch.as_tensor(venv.obs_rms.mean, dtype=torch.float32),
        torch.as_tensor(venv.obs_rms.var, dtype=torch.float32),
        obs_clip=OBS_CLIP,
        action_scale=recipe.action_scale,
        activation="tanh",
        meta=card,
    )


def _model_card(name: str, recipe: ExpertRecipe, layout: dict[str, tuple[int, int]]) -> dict:
    return {
        "name": name,
        "env_id": recipe.env_id,
        "env_version": recipe.env_id.rsplit("-", 1)[1],
        "layout_hash": layout_hash(recipe.env_id),
        "model_fingerprint": model_fingerprint(recipe.env_id),
        "obs_parts": list(layout),
        "part_sizes": {k: b - a for k, (a, b) in layout.items()},
        "hidden": list(recipe.hidden),
        "activation": "tanh",
        "obs_clip": OBS_CLIP,
        "action_scale": recipe.action_scale,
        **({"env_kwargs": dict(recipe.env_kwargs)} if recipe.env_kwargs else {}),
        **({"start_after": [dict(s) for s in recipe.start_after]} if recipe.start_after else {}),
    }


def evaluate_expert(
    policy: ExpertPolicy, recipe: ExpertRecipe, episodes: int, seed: int = EVAL_SEED
) -> EvalResult:
    """`policy`'s mean action on its recipe's unshaped task (deterministic episodes)."""
    env = make_task_env(recipe)
    layout = env.unwrapped.obs_layout
    try:
        return run_episodes(env, lambda obs: policy.act(obs, layout), episodes, seed)
    finally:
        env.close()


def save_policy(policy: ExpertPolicy, path: Path, extra: dict[str, Any]) -> None:
    save_checkpoint(path, policy.tensors(), {**policy.meta, **extra})


def _train_state(model: Any, venv: Any, meta: dict[str, Any]) -> tuple[dict, dict]:
    tensors = {f"policy/{k}": v for k, v in model.policy.state_dict().items()}
    opt_tensors, opt_meta = optimizer_state("optimizer", model.policy.optimizer)
    tensors.update(opt_tensors)
    norm_tensors, counts = normalizer_state(venv)
    tensors.update(norm_tensors)
    meta = {
        **meta,
        "num_timesteps": int(model.num_timesteps),
        "optimizer": opt_meta,
        "normalizer": counts,
    }
    return tensors, meta


def _restore(model: Any, venv: Any, tensors: dict, meta: dict) -> None:
    model.policy.load_state_dict(
        {k[len("policy/") :]: v for k, v in tensors.items() if k.startswith("policy/")}
    )
    load_optimizer_state("optimizer", model.policy.optimizer, tensors, meta["optimizer"])
    load_normalizer_state(venv, tensors, meta["normalizer"])
    model.num_timesteps = int(meta["num_timesteps"])


RESUME_FIXED = ("env_id", "hidden", "action_scale")
"""Recipe keys a resumed run must keep: they fix the saved policy's input and layer shapes and
what its outputs mean. The rest may change on resume: the budget, the reward and PPO settings,
and the starts (the press and through runs resumed with a new `start_after`, --reset-best)."""


def check_resumable(run: Path, saved: dict[str, Any], recipe: ExpertRecipe) -> None:
    """Raise ConfigError, before PPO is built, when `recipe` changes a `RESUME_FIXED` key of the
    run's saved recipe (loading its state would fail on shapes, or silently rescale actions)."""
    new = to_dict(recipe)
    changed = [k for k in RESUME_FIXED if k in saved and saved[k] != new[k]]
    if changed:
        diffs = ", ".join(f"{k} {saved[k]!r} (this recipe: {new[k]!r})" for k in changed)
        raise ConfigError(
            f"{run} holds a run trained with {diffs}; resume it with its own "
            f"{', '.join(changed)} or start another --run-dir"
        )


def train_expert(name: str, *, run_dir: str | Path | None = None, **options: Any) -> Path:
    """Train (or resume) expert `name`; returns the run folder. See the module docstring.

    Options: steps, resume, reset_best, config, overrides, publish, force_publish, log. The run
    folder is locked while training: a second trainer on the same folder is refused.
    """
    run = Path(run_dir) if run_dir is not None else Path("runs") / "experts" / name
    with run_lock(run):
        return _train_expert(name, run, **options)


def _train_expert(
    name: str,
    run: Path,
    *,
    steps: int | None = None,
    resume: bool = False,
    reset_best: bool = False,
    config: str | Path | None = None,
    overrides: tuple[str, ...] = (),
    publish: bool = True,
    force_publish: bool = False,
    log: Any = print,
) -> Path:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor, VecNormalize

    from hwm_agents.sb3.agent import without_log_files

    config = Path(config) if config is not None else recipe_path(name)
    recipe = load_config(
        ExpertRecipe, config, overrides, **({"steps": steps} if steps is not None else {})
    )
    state_path = run / "train_state"
    if checkpoint_exists(state_path) and not resume:
        raise FileExistsError(
            f"{run} already holds a run; pass --resume to continue it or --run-dir to start another"
        )
    leftovers = [f for f in ("curve.csv", "best.safetensors") if (run / f).exists()]
    if leftovers and not checkpoint_exists(state_path):  # a fresh start would mix two runs
        raise FileExistsError(
            f"{run} holds {', '.join(leftovers)} of an earlier run but no train_state to resume "
            "it from; choose another --run-dir or remove them"
        )
    state = load_checkpoint(state_path) if resume and checkpoint_exists(state_path) else None
    if state is not None:
        check_resumable(run, state[1].get("recipe", {}), recipe)
    run.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    venv = VecNormalize(
        VecMonitor(SubprocVecEnv([_Thunk(recipe)] * recipe.envs)),
        norm_obs=True,
        norm_reward=recipe.normalize_reward,
        clip_obs=OBS_CLIP,
        gamma=recipe.gamma,
    )
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=recipe.n_steps,
        batch_size=recipe.batch_size,
        n_epochs=recipe.epochs,
        learning_rate=recipe.learning_rate,
        gamma=recipe.gamma,
        gae_lambda=recipe.gae_lambda,
        clip_range=recipe.clip_range,
        ent_coef=recipe.ent_coef,
        max_grad_norm=recipe.max_grad_norm,
        seed=recipe.seed,
        device="cpu",
        verbose=0,
        policy_kwargs={"net_arch": list(recipe.hidden), "log_std_init": recipe.log_std_init},
    )
    without_log_files(model)
    wall, best = 0.0, -np.inf
    if state is not None:
        tensors, meta = state
        _restore(model, venv, tensors, meta)
        wall, best = float(meta["wall_s"]), float(meta["best_eval"])
        truncate_log(run / "curve.csv", model.num_timesteps, key="steps")
        log(f"resumed {name} at {model.num_timesteps} steps (best eval {best:.1f})")
        if reset_best:  # a changed evaluation (e.g. start_after) is not comparable with the old
            best = -np.inf
            log(f"{name}: best evaluation reset; the next one becomes best.*")
    elif recipe.init_from:
        warm_start(model, venv, recipe)
        log(f"{name}: policy warm-started from expert {recipe.init_from!r}")
    curve = run / "curve.csv"
    if not curve.exists():
        with open(curve, "w", newline="") as f:
            csv.writer(f).writerow(CURVE_FIELDS)
    try:
        while model.num_timesteps < recipe.steps:
            start = time.time()
            chunk = min(recipe.chunk_steps, recipe.steps - model.num_timesteps)
            model.learn(chunk, reset_num_timesteps=False)
            policy = export_policy(model, venv, name, recipe)
            result = evaluate_expert(policy, recipe, recipe.eval_episodes)
            wall += time.time() - start
            episodes = list(model.ep_info_buffer)
            row = (
                model.num_timesteps,
                round(wall, 1),
                round(float(np.mean([e["l"] for e in episodes])), 1) if episodes else "",
                round(float(np.mean([e["r"] for e in episodes])), 1) if episodes else "",
                round(result.mean_return, 1),
                round(result.std_return, 1),
                round(float(np.mean(result.lengths)), 1),
                round(result.success_rate, 2),
            )
            with open(curve, "a", newline="") as f:
                csv.writer(f).writerow(row)
            log(dict(zip(CURVE_FIELDS, row, strict=True)))
            if result.mean_return > best:
                best = result.mean_return
                save_policy(policy, run / "best", _training_record(recipe, model, wall, result))
            tensors, meta = _train_state(
                model, venv, {"wall_s": wall, "best_eval": best, "recipe": to_dict(recipe)}
            )
            save_checkpoint(state_path, tensors, meta)
    finally:
        venv.close()
    if publish:
        try:
            publish_expert(name, run, force=force_publish)
        except PublishRefusedError as err:
            log(f"{name}: not published: {err}")
    return run


def _training_record(recipe: ExpertRecipe, model: Any, wall: float, result: EvalResult) -> dict:
    return {
        "training": {
            "method": "stable-baselines3 PPO with documented shaping (hwm_agents.experts.shaping)",
            "recipe": to_dict(recipe),
            "steps": int(model.num_timesteps),
            "wall_s": round(wall, 1),
            **provenance(),
        },
        "training_eval": {
            **result.summary(),
            "seed": EVAL_SEED,
            "reward": "unshaped HWM" + (f" with {recipe.env_kwargs}" if recipe.env_kwargs else ""),
        },
    }


class PublishRefusedError(ValueError):
    """The library's policy is not known to be worse than the run's: it stays."""


def _evaluation(meta: dict) -> tuple[dict[str, Any], float | None]:
    """A policy record's training evaluation: (what it was judged on, its mean return)."""
    judged = meta.get("training_eval", {})
    setting = {k: judged.get(k) for k in ("episodes", "reward", "seed")}
    setting |= {"env_id": meta.get("env_id"), "start_after": meta.get("start_after")}
    return setting, judged.get("return_mean")


def publish_expert(
    name: str, run: str | Path, root: str | Path | None = None, force: bool = False
) -> Path:
    """Copy the run's best policy into the library folder and rewrite the manifest.

    Raises PublishRefusedError, changing nothing, when the library's policy scored higher on the
    same training evaluation or was judged on another one, unless `force`. A library policy with
    the same weights is left as it is: its card may carry the recorded cross-task evaluation
    (`hwm-zoo experts --record`), which the run's copy does not.
    """
    run = Path(run)
    root = Path(root) if root is not None else library_root()
    if not checkpoint_exists(run / "best"):
        raise FileNotFoundError(f"{run} has no evaluated policy (best.*) to publish yet")
    _, candidate = load_checkpoint(run / "best")  # verifies the digest before anything is copied
    published = root / name / f"{POLICY}.safetensors"
    if published.exists() and sha256_file(published) == sha256_file(run / "best.safetensors"):
        return write_manifest(root, [name])
    if published.exists() and not force:
        _, shipped = load_checkpoint(root / name / POLICY)
        (new_setting, new_return), (old_setting, old_return) = map(
            _evaluation, (candidate, shipped)
        )
        differ = [
            f"{k} {old_setting[k]!r} vs {v!r}"
            for k, v in new_setting.items()
            if old_setting[k] != v
        ]
        if differ or old_return is None or new_return is None:
            raise PublishRefusedError(
                f"the library's {name} and this run were judged on different training "
                f"evaluations ({'; '.join(differ) or 'a return is missing'}), so the run is not "
                "known to be better; force_publish (--force-publish) replaces it anyway"
            )
        if new_return < old_return:
            raise PublishRefusedError(
                f"its best evaluation ({new_return:.1f}) is below the library's {name} "
                f"({old_return:.1f}); force_publish (--force-publish) replaces it anyway"
            )
    for suffix in (".safetensors", ".json"):
        tmp = root / name / f".{POLICY}{suffix}.tmp"
        shutil.copyfile(run / f"best{suffix}", tmp)
        os.replace(tmp, root / name / f"{POLICY}{suffix}")
    _rename_tensor_file(root / name / f"{POLICY}.json")
    return write_manifest(root, [name])


def _rename_tensor_file(json_path: Path) -> None:
    """The copied record still names `best.safetensors`; point it at `policy.safetensors`."""
    import json

    from hwm_agents.common.checkpoint import atomic_write_text

    record = json.loads(json_path.read_text())
    record["tensors"] = f"{POLICY}.safetensors"
    atomic_write_text(json_path, json.dumps(record, indent=1, sort_keys=True) + "\n")
