"""The `hwm-zoo` command line: one subcommand per job (`plan`, and those other modules add).

A subcommand is a function that adds its parser (`_add_plan`) and a handler it sets as
`func`; `main` dispatches. Handlers import what they need, so `hwm-zoo --help` stays instant.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from importlib.resources import files
from pathlib import Path
from typing import Any

Handler = Callable[[argparse.Namespace], int]


def _add_plan(sub: argparse._SubParsersAction) -> None:
    from hwm_agents.semantic.base import BACKENDS, TAU
    from hwm_agents.semantic.http_chat import DEFAULT_API_KEY_ENV
    from hwm_agents.semantic.vocabulary import HWM_TASKS

    p = sub.add_parser(
        "plan",
        help="map an instruction to expert weights and a plan",
        description="Print the expert weights and the plan the semantic layer makes for an "
        "instruction, using the shipped expert library's cards.",
    )
    p.add_argument("instruction", help='e.g. "open the door and walk through it"')
    p.add_argument("--backend", choices=BACKENDS, default="embedding", help="default: embedding")
    p.add_argument(
        "--task",
        choices=[*HWM_TASKS, "all"],
        default="all",
        help="whose targets and predicates the plan may use (default: all tasks')",
    )
    p.add_argument("--temperature", type=float, default=TAU, help=f"softmax τ (default {TAU})")
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    rollout = p.add_argument_group(
        "rollout",
        "act out the plan with the trained experts, no learning: a = Σ wᵢπᵢ(s) "
        "(hwm_agents.hierarchical.PlanPolicy)",
    )
    rollout.add_argument(
        "--evaluate",
        type=int,
        metavar="N",
        help="episodes on --task's env (the plan then uses only the experts that can run there)",
    )
    rollout.add_argument(
        "--fusion",
        choices=("linear", "precision"),
        default="linear",
        help="how the experts' actions are mixed (default: linear)",
    )
    rollout.add_argument("--seed", type=int, default=0, help="first episode's seed (default 0)")
    http = p.add_argument_group("http backend")
    http.add_argument(
        "--base-url", help="OpenAI-compatible API root, e.g. http://127.0.0.1:11434/v1"
    )
    http.add_argument("--model", help="served model name, e.g. llama3.2")
    http.add_argument(
        "--api-key-env",
        default=DEFAULT_API_KEY_ENV,
        help=f"environment variable with the API key (default {DEFAULT_API_KEY_ENV})",
    )
    http.add_argument("--timeout", type=float, default=10.0, help="seconds per attempt")
    http.add_argument("--max-retries", type=int, default=2)
    p.set_defaults(func=_plan, parser=p)


def _plan(args: argparse.Namespace) -> int:
    from hwm_agents.experts import library_cards
    from hwm_agents.semantic.base import make_planner
    from hwm_agents.semantic.vocabulary import task_names

    options: dict[str, object] = {}
    if args.backend in ("embedding", "http"):
        options["temperature"] = args.temperature
    if args.backend == "http":
        if not args.base_url or not args.model:
            args.parser.error("--backend http needs --base-url and --model")
        options.update(
            base_url=args.base_url,
            model=args.model,
            api_key_env=args.api_key_env,
            timeout=args.timeout,
            max_retries=args.max_retries,
        )
    if args.evaluate is not None and (args.evaluate < 1 or args.task == "all"):
        args.parser.error("--evaluate needs N >= 1 and one --task (whose env it runs)")
    if args.seed < 0:
        args.parser.error(f"--seed must be >= 0, got {args.seed}")
    policy = None
    try:
        planner = make_planner(args.backend, **options)
        targets, predicates = task_names(args.task)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if args.evaluate is None:
                plan = planner.plan(args.instruction, library_cards(), targets, predicates)
            else:
                policy = _plan_policy(args, planner)
                plan = policy.plan
    except (ValueError, TypeError, FileNotFoundError) as err:
        print(f"hwm-zoo plan: error: {err}", file=sys.stderr)
        return 2
    for warning in caught:
        print(f"warning: {warning.message}", file=sys.stderr)
    if args.json and policy is None:
        print(plan.to_json())
        return 0
    if not args.json:
        _print_plan(plan)
    if policy is not None:
        result = policy.evaluate(args.evaluate, seed=args.seed).summary()
        if args.json:
            print(
                json.dumps(
                    {"plan": plan.to_dict(), "fusion": args.fusion, "seed": args.seed, **result},
                    indent=2,
                )
            )
        else:
            episodes = f"{args.evaluate} episode{'s' * (args.evaluate > 1)}"
            print(
                f"plan alone on {policy.env.spec.id} ({args.fusion} fusion, {episodes} from "
                f"seed {args.seed}): return {result['return_mean']:.1f} ± "
                f"{result['return_std']:.1f}, length {result['length_mean']:.0f}, success "
                f"{result['success_rate']:.0%}"
            )
    return 0


def _plan_policy(args: argparse.Namespace, planner: Any) -> Any:
    """The PlanPolicy that acts out `args.instruction` on `args.task`'s env."""
    import gymnasium as gym

    from hwm_agents.hierarchical import MetaWorldConfig, PlanPolicy
    from hwm_envs import ENV_IDS

    env_id = next(env_id for env_id, (task, _) in ENV_IDS.items() if task == args.task)
    config = MetaWorldConfig(instruction=args.instruction, fusion=args.fusion)
    return PlanPolicy(gym.make(env_id), config, planner=planner)


def _print_plan(plan: Any) -> None:
    print(f"instruction: {plan.instruction}")
    print(f"backend: {plan.backend}" + (" (fallback)" if "fallback" in plan.metadata else ""))
    if plan.metadata.get("low_confidence"):
        print("low confidence: no expert matches this instruction well")
    print("weights: " + "  ".join(f"{n}={w:.3f}" for n, w in plan.weights.items()))
    print("plan:")
    implied = set(plan.metadata.get("implied_steps", ()))
    for i, step in enumerate(plan.steps, 1):
        binding = ", ".join(f"{slot} <- {target}" for slot, target in step.binding.items())
        print(
            f"  {i}. {step.expert:<6} until {step.until or 'episode end'}"
            + (f"  [{binding}]" if binding else "")
            + (f'  "{step.clause}"' if step.clause else "")
            + ("  (implied)" if i - 1 in implied else "")
        )
        print("     weights: " + "  ".join(f"{n}={w:.3f}" for n, w in step.weights.items()))


def _add_train_expert(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train-expert",
        help="train (or resume) a library expert from its YAML recipe",
        description="Train expert NAME with SB3 PPO from zoo/experts/NAME/train.yaml, with "
        "periodic checkpoints in --run-dir; at the step budget the best evaluated policy is "
        "published to the library and the manifest rewritten, unless the library's policy "
        "scored higher on the same evaluation (--force-publish replaces it anyway).",
    )
    p.add_argument("name", help="expert name: a folder of zoo/experts (stand, walk, press, ...)")
    p.add_argument("--steps", type=int, help="total env steps (default: the recipe's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--run-dir", help="default: runs/experts/NAME")
    p.add_argument("--config", help="recipe YAML (default: zoo/experts/NAME/train.yaml)")
    p.add_argument("--no-publish", action="store_true", help="do not copy into the library")
    p.add_argument(
        "--force-publish",
        action="store_true",
        help="publish even when the library's policy scored higher on the same training "
        "evaluation, or was judged on another one (by default it stays)",
    )
    p.add_argument(
        "--reset-best",
        action="store_true",
        help="with --resume: forget the best evaluation so far (the recipe's evaluation changed, "
        "e.g. a new start_after), so the next one becomes best.*",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a recipe key (repeatable), e.g. --set envs=4",
    )
    p.set_defaults(func=_train_expert)


def _train_expert(args: argparse.Namespace) -> int:
    from hwm_agents.common.checkpoint import RunLockedError
    from hwm_agents.common.config import ConfigError
    from hwm_agents.experts.library import CARD_FILE, library_root
    from hwm_agents.experts.train import recipe_path, train_expert

    if args.config is None and not recipe_path(args.name).is_file():
        print(f"hwm-zoo train-expert: error: no recipe {recipe_path(args.name)}", file=sys.stderr)
        return 2
    if not args.no_publish and not (library_root() / args.name / CARD_FILE).is_file():
        print(
            f"hwm-zoo train-expert: error: the library has no expert {args.name!r} to publish "
            "into (its folder needs a card.json); --no-publish trains it into the run folder only",
            file=sys.stderr,
        )
        return 2
    if args.steps is not None and args.steps < 1:
        print("hwm-zoo train-expert: error: --steps must be >= 1", file=sys.stderr)
        return 2
    if args.force_publish and args.no_publish:
        print("hwm-zoo train-expert: error: --force-publish and --no-publish", file=sys.stderr)
        return 2
    if args.reset_best and not args.resume:
        print("hwm-zoo train-expert: error: --reset-best needs --resume", file=sys.stderr)
        return 2
    try:
        run = train_expert(
            args.name,
            steps=args.steps,
            resume=args.resume,
            reset_best=args.reset_best,
            run_dir=args.run_dir,
            config=args.config,
            overrides=tuple(args.overrides),
            publish=not args.no_publish,
            force_publish=args.force_publish,
            log=lambda row: print(row, flush=True),
        )
    except (ConfigError, FileExistsError, FileNotFoundError, ValueError, RunLockedError) as err:
        print(f"hwm-zoo train-expert: error: {err}", file=sys.stderr)
        return 2
    print(f"run folder: {run}")
    return 0


def _add_experts(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experts",
        help="evaluate the expert library on its own tasks and the others",
        description="Evaluate every trained expert (mean action, unshaped HWM reward, fixed "
        "seeds) on its own task and on every other task it can run on; print a table.",
    )
    p.add_argument("names", nargs="*", help="experts to evaluate (default: all with weights)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per cell (default 10)")
    p.add_argument("--own-task-only", action="store_true", help="skip the other tasks")
    p.add_argument("--video", metavar="DIR", help="record one own-task episode per expert")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    p.add_argument(
        "--record",
        action="store_true",
        help="write the rows into each expert's model card (and the manifest)",
    )
    p.set_defaults(func=_experts)


def _experts(args: argparse.Namespace) -> int:
    from hwm_agents.common.checkpoint import CheckpointError
    from hwm_agents.experts.evaluate import evaluate_library, format_table, record_evaluation

    if args.episodes < 1:
        print("hwm-zoo experts: error: --episodes must be >= 1", file=sys.stderr)
        return 2
    if args.json and not Path(args.json).resolve().parent.is_dir():
        print(f"hwm-zoo experts: error: no folder for --json {args.json}", file=sys.stderr)
        return 2
    if args.record and args.own_task_only:  # the card's cross-task table would lose its rows
        print(
            "hwm-zoo experts: error: --record needs every task, not --own-task-only",
            file=sys.stderr,
        )
        return 2
    try:
        rows = evaluate_library(
            args.names or None,
            args.episodes,
            video_dir=args.video,
            own_task_only=args.own_task_only,
        )
    except (KeyError, CheckpointError, ValueError) as err:
        print(f"hwm-zoo experts: error: {err}", file=sys.stderr)
        return 2
    if not rows:
        print("no expert has trained weights yet; train one with `hwm-zoo train-expert NAME`")
        return 1
    print(format_table(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    if args.record:
        record_evaluation(rows)
    return 0


def _add_train(sub: argparse._SubParsersAction) -> None:
    from hwm_agents.registry import AGENTS

    p = sub.add_parser(
        "train",
        help="train one agent on one env (resumable, periodic evaluation)",
        description="Train AGENT on ENV for --steps env steps with periodic evaluation and "
        "atomic checkpoints in --out; rerunning the command resumes; a finished job is skipped. "
        "The agent's defaults apply, but ppo and sac on an HWM env start from HumanoidBench's "
        "settings (zoo/configs/agents/{ppo,sac}.yaml, as the leaderboard); --set goes on top.",
    )
    p.add_argument("agent", choices=sorted(AGENTS))
    p.add_argument("env", help="a Gymnasium id, e.g. HWM-Walk-v0 or Pendulum-v1")
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--out", required=True, help="job folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-every", type=int, default=5000)
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument(
        "--final-eval-episodes",
        type=int,
        default=None,
        help="episodes of the last evaluation, at --steps (default: --eval-episodes)",
    )
    p.add_argument("--checkpoint-every", type=int, default=5000)
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.add_argument(
        "--video",
        action="store_true",
        help="at the end, record one evaluation episode of the final agent as eval.mp4",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an agent config key (repeatable), e.g. --set planning=cpu",
    )
    p.set_defaults(func=_train)


def _train(args: argparse.Namespace) -> int:
    import gymnasium as gym

    from hwm_agents.common.checkpoint import CheckpointError, RunLockedError
    from hwm_agents.common.config import ConfigError, parse_overrides
    from hwm_agents.sb3.config import ALGOS, task_settings
    from hwm_envs import ENV_IDS
    from hwm_zoo.train import record_video, run_job

    try:
        gym.spec(args.env)
        overrides: list[str] | dict[str, Any] = args.overrides
        if args.agent in ALGOS and args.env in ENV_IDS:  # HumanoidBench's settings, as leaderboard
            overrides = {**task_settings(args.agent, args.env), **parse_overrides(args.overrides)}
        run_job(
            args.agent,
            args.env,
            args.steps,
            args.out,
            overrides=overrides,
            seed=args.seed,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            final_eval_episodes=args.final_eval_episodes,
            checkpoint_every=args.checkpoint_every,
            progress=args.progress,
            log=lambda row: print(row, flush=True),
        )
        if args.video:
            print(f"video: {record_video(args.agent, args.env, args.out)}")
    except (
        ConfigError,
        CheckpointError,
        ValueError,
        TypeError,
        KeyError,
        FileNotFoundError,
        RunLockedError,
        gym.error.Error,
    ) as err:
        print(f"hwm-zoo train: error: {err}", file=sys.stderr)
        return 2
    return 0


def _add_leaderboard(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "leaderboard",
        help="train, evaluate and tabulate a preset's agents head to head",
        description="Run every job of a preset (agents x tasks x seeds; finished jobs are "
        "skipped, interrupted ones resume) and write leaderboard.md/.csv/.json and "
        "curves_<task>.png to --out. Without --preset the quick preset applies; the other "
        "flags override the preset's choices.",
    )
    presets = sorted(
        f.name.removesuffix(".yaml")
        for f in (files("hwm_zoo") / "configs" / "presets").iterdir()
        if f.name.endswith(".yaml")
    )
    p.add_argument(
        "--preset",
        default="quick",
        help=f"a preset of zoo/configs/presets ({', '.join(presets)}) or the path of "
        "a preset YAML (default: quick)",
    )
    p.add_argument(
        "--agents",
        nargs="+",
        metavar="AGENT",
        help="entries of zoo/configs/agents, e.g. tdmpc2 dreamerv3 ppo sac",
    )
    p.add_argument("--tasks", nargs="+", metavar="TASK", help="stand walk run reach door")
    p.add_argument("--seeds", nargs="+", type=int, metavar="SEED")
    p.add_argument("--steps", type=int, help="env steps per run, for every agent")
    p.add_argument("--backend", default="local", help="local (process pool, default) or ray")
    p.add_argument(
        "--address", help="Ray cluster address (default: RAY_ADDRESS, else a local Ray instance)"
    )
    p.add_argument(
        "--workers",
        type=int,
        help="local backend: parallel jobs (default: CPU cores / threads per job)",
    )
    p.add_argument("--out", help="results folder (default: results/<preset>)")
    p.add_argument(
        "--video",
        action=argparse.BooleanOptionalAction,
        help="record (or not) eval.mp4 for every job (default: the preset's video setting)",
    )
    only = p.add_mutually_exclusive_group()
    only.add_argument(
        "--table-only",
        action="store_true",
        help="run nothing; rebuild the table from the job folders",
    )
    only.add_argument(
        "--status",
        action="store_true",
        help="run nothing; print each job's state, the env steps it has left and about how "
        "long they take at the pace its runs measured",
    )
    p.add_argument("--no-progress", action="store_true", help="status lines instead of bars")
    p.set_defaults(func=_leaderboard)


def _names(values: list[str] | None) -> list[str] | None:
    """`--agents a b,c` → [a, b, c]."""
    return None if values is None else [n for v in values for n in v.split(",") if n]


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _status(preset: Any, out: str | None) -> int:
    """`--status`: the jobs' states and what they have left; nothing runs or is written."""
    from hwm_zoo.leaderboard import plan_jobs, sweep_folder
    from hwm_zoo.leaderboard.config import budget_text
    from hwm_zoo.leaderboard.status import format_status, sweep_status

    folder = sweep_folder(preset, out)
    print(budget_text(preset))
    print(f"in {folder}/:\n")
    print(format_status(sweep_status(plan_jobs(preset, folder)), preset.threads_per_job))
    return 0


def _leaderboard(args: argparse.Namespace) -> int:
    import signal

    from hwm_agents.common.config import ConfigError
    from hwm_zoo.leaderboard import (
        LeaderboardError,
        load_preset,
        run_leaderboard,
        table_preset,
        with_choices,
    )

    # SIGTERM (a cluster scheduler, `kill`) stops the sweep like Ctrl-C: workers stopped, every
    # job left at its last checkpoint.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        if args.steps is not None and args.steps < 1:
            raise LeaderboardError(f"--steps must be >= 1, got {args.steps}")
        full = load_preset(args.preset)
        preset = with_choices(
            full,
            agents=_names(args.agents),
            tasks=_names(args.tasks),
            seeds=args.seeds,
            steps=args.steps,
            video=args.video,
        )
        if args.status:
            return _status(preset, args.out)
        result = run_leaderboard(
            preset,
            args.out,
            backend=args.backend,
            address=args.address,
            workers=args.workers,
            run=not args.table_only,
            progress=not args.no_progress and sys.stderr.isatty(),
            log=lambda line: print(line, flush=True),
            table=table_preset(full, preset),  # --agents/--tasks/--seeds narrow the run only
        )
    except (ConfigError, LeaderboardError, FileNotFoundError) as err:
        print(f"hwm-zoo leaderboard: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: rerun the same command to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print()
    print(result["markdown"])
    print(f"written: {result['out']}/leaderboard.md, .csv, .json and curves_<task>.png")
    failed = [o for o in result["outcomes"] if o["status"] == "failed"]
    return 1 if failed else 0


SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_plan,
    _add_train_expert,
    _add_experts,
    _add_train,
    _add_leaderboard,
]
"""Parser builders, one per subcommand; add yours here."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hwm-zoo", description="HWM agent zoo command line.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # every subcommand may render (--video), and a headless machine has no display to default to
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "func", None)
    if handler is None:
        parser.print_help()
        return 0
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
