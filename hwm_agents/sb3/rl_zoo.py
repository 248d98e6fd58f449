"""Our SB3 configs in rl-baselines3-zoo's hyperparameter format, so the zoo trains them too.

    python -m rl_zoo3.train --algo ppo --env HWM-Walk-v0 --gym-packages hwm_envs \\
        -f logs/ --conf-file zoo/configs/rl_zoo/ppo.yml

`zoo/configs/rl_zoo/{ppo,sac}.yml` hold one entry per HWM env id; `rl_zoo_entry(config)` is
what an entry must say for our config of that task (a test keeps the two in step). rl-zoo
evaluates `policy_kwargs` (and a string `normalize`) as Python; `parse_python_kwargs` reads the
subset our entries write (`dict(...)` calls of literals, lists, tuples, `nn.<activation>`, a
leading minus) without running code, and refuses anything else (e.g. a `{...}` dict literal).
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

from hwm_agents.common.config import load_yaml
from hwm_agents.sb3.config import ACTIVATIONS, SB3PPOConfig, SB3SACConfig, configs_root

# The rl-zoo keys our entries use that rl-zoo itself consumes; every other key of an entry goes
# to the algorithm's constructor (`SB3_KEYS` of the config).
RL_ZOO_KEYS: tuple[str, ...] = ("n_timesteps", "policy", "n_envs", "normalize", "policy_kwargs")
POLICY = "MlpPolicy"


def rl_zoo_path(algo: str) -> Path:
    if algo not in ("ppo", "sac"):
        raise ValueError(f"algo must be 'ppo' or 'sac', got {algo!r}")
    return configs_root() / "rl_zoo" / f"{algo}.yml"


def load_rl_zoo(algo: str) -> dict[str, dict[str, Any]]:
    """The rl-zoo hyperparameter file of `algo`: env id → entry."""
    return load_yaml(rl_zoo_path(algo))


def _python_literal(value: Any) -> str:
    if isinstance(value, dict):
        return "dict(" + ", ".join(f"{k}={_python_literal(v)}" for k, v in value.items()) + ")"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_python_literal(v) for v in value) + "]"
    return repr(value)


def rl_zoo_entry(config: SB3PPOConfig | SB3SACConfig, n_timesteps: int | float) -> dict[str, Any]:
    """The rl-zoo entry that trains `config` for `n_timesteps` (None-valued keys are left out:
    rl-zoo would refuse them, and SB3's default is None)."""
    if not isinstance(config, (SB3PPOConfig, SB3SACConfig)):
        raise TypeError(f"expected an SB3PPOConfig or SB3SACConfig, got {type(config).__name__}")
    entry: dict[str, Any] = {"n_timesteps": n_timesteps, "policy": POLICY, "n_envs": config.n_envs}
    if config.normalize:
        default = config.norm_reward and config.clip_obs == 10.0
        entry["normalize"] = (
            True
            if default
            else _python_literal(
                {"norm_obs": True, "norm_reward": config.norm_reward, "clip_obs": config.clip_obs}
            )
        )
    else:
        entry["normalize"] = False
    entry.update({k: v for k, v in config.sb3_kwargs().items() if v is not None})
    policy_kwargs = config.policy_kwargs()
    activation = ACTIVATIONS[policy_kwargs.pop("activation_fn")]
    text = _python_literal(policy_kwargs)
    entry["policy_kwargs"] = f"{text[:-1]}, activation_fn=nn.{activation})"
    return entry


_ALLOWED_NODES = (
    ast.Expression,
    ast.Call,
    ast.keyword,
    ast.List,
    ast.Tuple,
    ast.Constant,
    ast.Name,
    ast.Attribute,
    ast.UnaryOp,
    ast.USub,
    ast.Load,
)


def parse_python_kwargs(text: str) -> dict[str, Any]:
    """Evaluate an rl-zoo kwargs string such as `"dict(net_arch=[256, 256],
    activation_fn=nn.ReLU)"` allowing only `dict(...)`, literals and `nn.<activation>`."""
    import torch.nn as nn

    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as err:
        raise ValueError(f"{text!r} is not a Python expression: {err.msg}") from None
    allowed_activations = set(ACTIVATIONS.values())
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED_NODES):
            raise ValueError(f"{text!r}: {type(node).__name__} is not allowed in kwargs strings")
        if isinstance(node, ast.Call) and not (
            isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args
        ):
            raise ValueError(f"{text!r}: only dict(key=value, ...) calls are allowed")
        if isinstance(node, ast.Name) and node.id not in ("dict", "nn"):
            raise ValueError(f"{text!r}: unknown name {node.id!r}")
        if isinstance(node, ast.Attribute) and not (
            isinstance(node.value, ast.Name)
            and node.value.id == "nn"
            and node.attr in allowed_activations
        ):
            raise ValueError(
                f"{text!r}: only nn.<activation> attributes are allowed "
                f"({sorted(allowed_activations)})"
            )
    if not isinstance(tree.body, ast.Call):
        raise ValueError(f"{text!r} must be a dict(...) expression")
    namespace = {"dict": dict, "nn": nn}
    return eval(compile(tree, "<rl-zoo kwargs>", "eval"), {"__builtins__": {}}, namespace)
