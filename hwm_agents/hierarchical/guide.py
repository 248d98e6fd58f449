"""The experts' side of one env: its plan runner and what each frozen expert is fed.

An `ExpertGuide` is bound to one env (the training env, or an evaluation env): each step it
reads the env's predicates, advances the plan (`PlanRunner`), and runs every expert on the
observation parts it consumes. An expert's target slot (reach's `goal_rel`) is fed the env
observation part the current plan step binds to it (`handle_rel` on the door); when the step
binds nothing, the env's only target part of the right size stands in (a door has one target,
the handle), else zeros — the goal at the hand, i.e. "hold the hand still".

`select_experts` and `build_planner` assemble what a guide needs from a `MetaWorldConfig`; the
MetaWorld agent and the plan alone (`composition.PlanPolicy`) both use them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from hwm_agents.experts.policy import ExpertPolicy
from hwm_agents.hierarchical.config import MetaWorldConfig
from hwm_agents.hierarchical.plan_runner import PlanRunner, ReplanFn
from hwm_agents.semantic.base import Planner, Stall, make_planner, replan
from hwm_agents.semantic.cards import ExpertCard
from hwm_agents.semantic.plan import Plan

HWM_ATTRIBUTES = ("obs_layout", "predicates", "targets", "target_parts", "instruction")
STD_FLOOR = 1e-3
"""Smallest expert std the guide reports (a zero std would be infinite precision in fusion)."""


def check_hwm_env(env: gym.Env) -> Any:
    """env.unwrapped, if it publishes what the MetaWorld agent plans with; else a clear error."""
    base = env.unwrapped
    missing = [name for name in HWM_ATTRIBUTES if not hasattr(base, name)]
    if missing:
        raise TypeError(
            f"{type(base).__name__} lacks {missing}: the MetaWorld agent needs an "
            "HWM env (an instruction, predicates, targets and a named observation "
            "layout), e.g. gym.make('HWM-Door-v0')"
        )
    return base


def expert_digest(expert: ExpertPolicy) -> str:
    """sha256 over an expert's tensors: a checkpoint names exactly the experts it learned with."""
    digest = hashlib.sha256()
    for name, tensor in sorted(expert.tensors().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def build_planner(cfg: MetaWorldConfig) -> Planner:
    """The planner backend `cfg` names, with its settings."""
    if cfg.planner == "http":
        return make_planner(
            "http",
            base_url=cfg.planner_base_url,
            model=cfg.planner_model,
            temperature=cfg.planner_temperature,
        )
    if cfg.planner == "embedding":
        return make_planner("embedding", temperature=cfg.planner_temperature)
    return make_planner("uniform")


def asking_again(
    planner: Planner, instruction: str, cards: Sequence[ExpertCard], env: gym.Env
) -> ReplanFn:
    """The plan runner's replan callback: ask `planner` again about `instruction`, telling it
    which step of which plan stalled and what holds now (`Stall`)."""
    base = check_hwm_env(env)

    def ask(plan: Plan, step: int, predicates: Mapping[str, bool]) -> Plan:
        stall = Stall(plan, step, predicates)
        return replan(planner, instruction, cards, base.targets(), base.predicates(), stall)

    return ask


def select_experts(
    env: gym.Env, cfg: MetaWorldConfig, library: dict[str, ExpertPolicy] | None = None
) -> tuple[tuple[ExpertPolicy, ...], tuple[ExpertCard, ...]]:
    """The experts (and their cards) that act on `env`: `library` or the shipped library's
    trained ones, narrowed to `cfg.experts` when set, keeping those that can run on `env`
    (an expert `cfg.experts` names that cannot is an error; so is none at all)."""
    from hwm_agents.experts.library import has_weights, library_cards, load_expert

    base = check_hwm_env(env)
    cards = {card.name: card for card in library_cards()}
    if library is None:
        names = cfg.experts or [name for name in cards if has_weights(name)]
        library = {name: load_expert(name) for name in names}
    elif not isinstance(library, dict) or not all(
        isinstance(e, ExpertPolicy) for e in library.values()
    ):
        raise TypeError(
            "library must map expert names to ExpertPolicy objects "
            "(hwm_agents.experts.load_library())"
        )
    elif cfg.experts is not None:
        missing = [name for name in cfg.experts if name not in library]
        if missing:
            raise KeyError(
                f"config.experts names {missing}, not in the library given ({sorted(library)})"
            )
        library = {name: library[name] for name in cfg.experts}
    action_dim = int(np.prod(env.action_space.shape))
    chosen, chosen_cards, skipped = [], [], []
    for name, expert in library.items():
        if name not in cards:
            raise KeyError(
                f"expert {name!r} has no card in the library ({sorted(cards)}); "
                "the planner matches instructions against cards"
            )
        runs = (
            expert.action_dim == action_dim
            and expert_sources(expert, cards[name], base.obs_layout, base.target_parts) is not None
        )
        if not runs:
            skipped.append(name)
            continue
        chosen.append(expert)
        chosen_cards.append(cards[name])
    if skipped and cfg.experts is not None:
        raise ValueError(
            f"experts {skipped} cannot run on this env (its observation parts "
            f"are {sorted(base.obs_layout)}, its targets {base.target_parts})"
        )
    if not chosen:
        raise ValueError(
            "no trained expert can run on this env; train one with `hwm-zoo train-expert NAME`"
        )
    return tuple(chosen), tuple(chosen_cards)


def _size(part: slice) -> int:
    return part.stop - part.start


def expert_sources(
    expert: ExpertPolicy,
    card: ExpertCard,
    layout: Mapping[str, slice],
    target_parts: Mapping[str, str],
) -> dict[str, str | None] | None:
    """For each part the expert reads: the env part that feeds it by default (None: zeros, for a
    target slot with no unique stand-in); None if the expert cannot run on this layout."""
    sources: dict[str, str | None] = {}
    for part in expert.obs_parts:
        size = expert.part_sizes[part]
        if part in layout and _size(layout[part]) == size:
            sources[part] = part
        elif part == card.target_slot:
            fits = [
                p
                for p in dict.fromkeys(target_parts.values())
                if p in layout and _size(layout[p]) == size
            ]
            sources[part] = fits[0] if len(fits) == 1 else None
            if not fits:
                return None  # no env target can ever feed the slot
        else:
            return None
    return sources


class ExpertGuide:
    """Plan runner + expert inputs for one env; `step(obs)` gives w and the experts' actions."""

    def __init__(
        self,
        env: gym.Env,
        experts: Sequence[ExpertPolicy],
        cards: Sequence[ExpertCard],
        plan: Plan,
        *,
        to_agent: Callable[[np.ndarray], np.ndarray],
        replan: ReplanFn | None,
        stall_steps: int,
        distributions: bool = False,
    ) -> None:
        self.env = env
        self.base = check_hwm_env(env)
        self.layout = dict(self.base.obs_layout)
        self.experts = tuple(experts)
        self.cards = tuple(cards)
        self.to_agent = to_agent
        self.distributions = distributions
        self.sources = []
        for expert, card in zip(self.experts, self.cards, strict=True):
            sources = expert_sources(expert, card, self.layout, self.base.target_parts)
            if sources is None:
                raise ValueError(
                    f"expert {expert.name!r} cannot run on this env: it reads "
                    f"{list(expert.obs_parts)}, the env has {sorted(self.layout)} "
                    f"and targets {self.base.target_parts}"
                )
            self.sources.append(sources)
        self.runner = PlanRunner.for_env(
            plan,
            env,
            self.cards,
            stall_steps=stall_steps,
            replan=replan,
        )

    def reset(self, plan: Plan | None = None) -> None:
        self.runner.reset(plan)

    def step(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Advance the plan on the env's predicates; return w (N,), the experts' mean actions
        (N, A) in the agent's units and, with `distributions`, their stds (N, A), floored at
        `STD_FLOOR`."""
        self.runner.update(self.base.predicates())
        binding = self.runner.binding
        means, stds = [], []
        for expert, sources in zip(self.experts, self.sources, strict=True):
            parts = {}
            for part, source in sources.items():
                source = binding.get(part, source) if source != part else part
                parts[part] = (
                    obs[self.layout[source]]
                    if source is not None
                    else np.zeros(expert.part_sizes[part], np.float32)
                )
            if self.distributions:
                gaussian = expert.distribution(parts)
                means.append(gaussian.mean)
                stds.append(gaussian.std)
            else:
                means.append(expert.act(parts))
        actions = self.to_agent(np.stack(means))
        if not self.distributions:
            return self.runner.weight_vector(), actions, None
        # std in agent units: the same affine map without its offset
        unit = self.to_agent(np.ones_like(actions)) - self.to_agent(np.zeros_like(actions))
        stds = np.maximum(np.stack(stds) * np.abs(unit), STD_FLOOR).astype(np.float32)
        return self.runner.weight_vector(), actions, stds
