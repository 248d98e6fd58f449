"""What a sweep runs: presets, leaderboard entries (agent YAMLs) and the jobs they expand to.

A preset (`zoo/configs/presets/<name>.yaml`) names entries, tasks, seeds and budgets. An entry
(`zoo/configs/agents/<entry>.yaml`) is a registered agent (`agent:`, default: the file's stem)
with a `default:` section and one section per task of config overrides; `extends: <entry>`
starts from another entry's settings, so an ablation is one more YAML file of the keys it
changes. A job's settings are, in increasing precedence: the base entry's (`extends`), the
entry's `default`, its task's section, the preset's `overrides` for the entry, and `threads` =
`threads_per_job`.
Everything is validated here, in the launching process, before any job runs.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hwm_agents.common.config import ConfigError, for_task, from_dict, load_yaml, task_sections
from hwm_agents.sb3.config import configs_root
from hwm_envs import ENV_IDS
from hwm_zoo.job_identity import JobRecordError, job_mismatch, read_job_record

TASKS: tuple[str, ...] = tuple(task for task, _ in ENV_IDS.values())
ENV_ID_OF: dict[str, str] = {task: env_id for env_id, (task, _) in ENV_IDS.items()}
BAR_OF: dict[str, float] = {task: bar for task, bar in ENV_IDS.values()}
PER_ENTRY_KEYS = (
    "steps",
    "eval_every",
    "eval_episodes",
    "final_eval_episodes",
    "checkpoint_every",
    "gpus_per_job",
)
OPTIONAL_KEYS = {"checkpoint_every": "eval_every", "final_eval_episodes": "eval_episodes"}
"""Per-entry keys that may be None, and the key they then take their value from."""


class LeaderboardError(ValueError):
    """A bad name or a sweep that cannot start; the message lists the valid choices."""


def presets_root() -> Path:
    return configs_root() / "presets"


def agents_root() -> Path:
    return configs_root() / "agents"


def _stems(folder: Path) -> list[str]:
    return sorted(path.stem for path in folder.glob("*.yaml"))


def preset_names() -> list[str]:
    return _stems(presets_root())


def entry_names() -> list[str]:
    """Every leaderboard entry: one per YAML file in `zoo/configs/agents`."""
    return _stems(agents_root())


@dataclass(frozen=True)
class Entry:
    """A leaderboard row: a registered agent and its per-task config overrides, on top of the
    entry it extends (if any)."""

    name: str
    agent: str
    path: Path
    sections: dict[str, dict[str, Any]]
    base: Entry | None = None

    def settings(self, task: str) -> dict[str, Any]:
        """The base entry's settings for `task`, then the YAML's `default:` section, then the
        task's: a key this file sets in `default` wins over the base's task sections too."""
        inherited = self.base.settings(task) if self.base else {}
        return {**inherited, **for_task(self.sections, task)}


def load_entry(name: str) -> Entry:
    """Entry `name` from its YAML (and the ones it extends), its sections checked (their keys
    are checked per job)."""
    return _load_entry(name, ())


def _load_entry(name: str, extending: tuple[str, ...]) -> Entry:
    """`load_entry`, called from the entries in `extending`, which extend it in turn."""
    from hwm_agents.registry import AGENTS

    path = agents_root() / f"{name}.yaml"
    if not path.is_file():
        raise LeaderboardError(f"unknown agent {name!r}; valid: {', '.join(entry_names())}")
    data = load_yaml(path)
    base = _base_entry(path, data.pop("extends", None), (*extending, name))
    agent = data.pop("agent", base.agent if base else name)
    if agent not in AGENTS:
        raise ConfigError(
            f"{path}: key 'agent': {agent!r} is not a registered agent "
            f"({', '.join(sorted(AGENTS))}); register its class in "
            f"hwm_agents/registry.py"
        )
    if base and agent != base.agent:
        raise ConfigError(
            f"{path}: key 'agent': {agent!r}, but it extends {base.name!r}, an entry of "
            f"{base.agent!r}: its settings are {base.agent}'s config keys"
        )
    sections = task_sections(path, data, TASKS, other_keys=("agent", "extends"))
    return Entry(name, agent, path, sections, base)


def _base_entry(path: Path, base: Any, chain: tuple[str, ...]) -> Entry | None:
    """The entry that `path`'s `extends:` names, loaded; a chain that comes back is an error."""
    if base is None:
        return None
    if not isinstance(base, str) or base not in entry_names():
        raise ConfigError(
            f"{path}: key 'extends': {base!r} is not an entry; valid: {', '.join(entry_names())}"
        )
    if base in chain:
        raise ConfigError(f"{path}: key 'extends': a cycle: {' -> '.join((*chain, base))}")
    return _load_entry(base, chain)


def config_class(agent: str) -> type:
    """The config dataclass of a registered agent (`CONFIG`, or its `config` argument's type)."""
    from hwm_agents.registry import agent_class

    cls = agent_class(agent)
    config = getattr(cls, "CONFIG", None)
    if config is None:
        hint = typing.get_type_hints(cls.__init__).get("config")
        options = [t for t in typing.get_args(hint) or (hint,) if dataclasses.is_dataclass(t)]
        if len(options) != 1:
            raise ConfigError(f"agent {agent!r}: cannot tell its config dataclass from {hint}")
        config = options[0]
    return config


def _check_per_entry(key: str, value: Any, entries: tuple[str, ...]) -> None:
    """`value` is a number, or a mapping of entry (or `default`) to a number. The mapping may
    name entries the sweep leaves out (`--agents` picks a subset)."""
    kind = float if key == "gpus_per_job" else int
    values = value if isinstance(value, Mapping) else {"default": value}
    unknown = set(values) - {"default", *entry_names()}
    if unknown:
        raise ValueError(
            f"key {key!r}: {sorted(unknown)} are neither agents ("
            f"{', '.join(entry_names())}) nor 'default'"
        )
    for name, item in values.items():
        bad = (
            isinstance(item, bool)
            or not isinstance(item, (int, kind))
            or item < (0 if key == "gpus_per_job" else 1)
        )
        if bad:
            raise ValueError(
                f"key {key!r}: {name}: {item!r} is not a "
                f"{'number >= 0' if kind is float else 'positive integer'}"
            )
    if isinstance(value, Mapping) and "default" not in value and set(entries) - set(value):
        raise ValueError(
            f"key {key!r}: no value for {sorted(set(entries) - set(value))} (add a 'default')"
        )


@dataclass(frozen=True)
class Preset:
    """A sweep: entries × tasks × seeds, with budgets and how the table reads them.

    `steps`, `eval_every`, `eval_episodes`, `final_eval_episodes`, `checkpoint_every` and
    `gpus_per_job` are a number or a mapping `{entry: number, default: number}` (model-based
    agents get fewer steps on CPU). `final_eval_episodes` is the last evaluation's, the one the
    table reports: more episodes there than along the curve make the result less noisy (on door
    one fall in 3 episodes moves the mean by ~280) at a fraction of the cost.
    """

    name: str
    agents: tuple[str, ...]
    tasks: tuple[str, ...]
    steps: Any
    description: str = ""
    seeds: tuple[int, ...] = (0,)
    eval_every: Any = 5000
    eval_episodes: Any = 5
    final_eval_episodes: Any = None  # None: eval_episodes
    checkpoint_every: Any = None  # None: eval_every
    threads_per_job: int = 1  # torch threads (and OMP_NUM_THREADS) of every job
    gpus_per_job: Any = 0  # what a Ray task reserves; the local backend uses device="auto"
    video: bool = False  # record one evaluation episode per finished job (eval.mp4)
    ours: str | None = None  # the entry the improvement column is computed for
    baselines: tuple[str, ...] | None = None  # None: every entry but ours and its variants
    reference_experts: bool = False  # show the pretrained experts' measured returns
    reference_plan: bool = False  # show `ours`'s plan alone (Σ wᵢπᵢ, no learning), measured
    overrides: Any = field(default_factory=dict)  # {entry: {config key: value}}

    def __post_init__(self) -> None:
        for key, names, valid in (
            ("agents", self.agents, entry_names()),
            ("tasks", self.tasks, TASKS),
        ):
            if not names:
                raise ValueError(f"key {key!r}: at least one is needed; valid: {', '.join(valid)}")
            unknown = [n for n in names if n not in valid]
            if unknown:
                raise LeaderboardError(
                    f"unknown {key[:-1]} {unknown[0]!r}; valid: {', '.join(valid)}"
                )
            if len(set(names)) != len(names):
                raise ValueError(f"key {key!r}: {list(names)} repeats a name")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise ValueError(f"key 'seeds': {list(self.seeds)} must be distinct integers >= 0")
        if self.threads_per_job < 1:
            raise ValueError(f"key 'threads_per_job': must be >= 1, got {self.threads_per_job}")
        for key in PER_ENTRY_KEYS:
            value = getattr(self, key)
            if not (key in OPTIONAL_KEYS and value is None):
                _check_per_entry(key, value, self.agents)
        for key, names in (
            ("ours", [self.ours] if self.ours else []),
            ("baselines", self.baselines or ()),
        ):
            unknown = [n for n in names if n not in entry_names()]
            if unknown:
                raise ValueError(
                    f"key {key!r}: {unknown} are not agents; valid: {', '.join(entry_names())}"
                )
        if not isinstance(self.overrides, Mapping) or not all(
            isinstance(v, Mapping) for v in self.overrides.values()
        ):
            raise ValueError("key 'overrides': must map an agent to a mapping of config keys")
        unknown = set(self.overrides) - set(entry_names())
        if unknown:
            raise ValueError(
                f"key 'overrides': unknown agents {sorted(unknown)}; valid: "
                f"{', '.join(entry_names())}"
            )

    def value(self, key: str, entry: str) -> Any:
        """A per-entry setting for `entry` (an unset key of OPTIONAL_KEYS takes its fallback's)."""
        value = getattr(self, key)
        if key in OPTIONAL_KEYS and value is None:
            return self.value(OPTIONAL_KEYS[key], entry)
        return value.get(entry, value.get("default")) if isinstance(value, Mapping) else value

    @property
    def ours_entry(self) -> str | None:
        """`ours` when this sweep runs it (else the table has no improvement column)."""
        return self.ours if self.ours in self.agents else None

    def baseline_entries(self) -> tuple[str, ...]:
        """The entries `ours` is compared with (of those this sweep runs): `baselines`, or every
        entry that is neither ours nor a variant of its agent (an ablation)."""
        if self.ours_entry is None:
            return ()
        if self.baselines is not None:
            return tuple(e for e in self.baselines if e in self.agents)
        ours = load_entry(self.ours_entry).agent
        return tuple(e for e in self.agents if load_entry(e).agent != ours)


def load_preset(name: str) -> Preset:
    """A preset by name (`zoo/configs/presets/<name>.yaml`) or by the path of a YAML file."""
    path = Path(name)
    if path.suffix not in (".yaml", ".yml"):
        path = presets_root() / f"{name}.yaml"
        if not path.is_file():
            raise LeaderboardError(
                f"unknown preset {name!r}; valid: "
                f"{', '.join(preset_names())} (or the path of a preset YAML)"
            )
    data = load_yaml(path)
    if "name" in data:
        raise ConfigError(f"{path}: key 'name' is the file's stem; remove it")
    try:
        return from_dict(Preset, {"name": path.stem, **data}, where=str(path))
    except ConfigError as err:  # errors of __post_init__ do not name the file
        raise ConfigError(err if str(path) in str(err) else f"{path}: {err}") from None


def table_preset(preset: Preset, chosen: Preset) -> Preset:
    """The preset whose jobs a sweep of `chosen` (`preset` with the command line's choices)
    tabulates: `preset`'s agents, tasks and seeds and any `chosen` adds, at `chosen`'s budgets.
    A sweep narrowed to one agent or seed thus keeps the rest of its folder's table, and an
    agent added on the command line joins it."""

    def union(mine: tuple[Any, ...], added: tuple[Any, ...]) -> tuple[Any, ...]:
        return (*mine, *(x for x in added if x not in mine))

    return dataclasses.replace(
        chosen,
        agents=union(preset.agents, chosen.agents),
        tasks=union(preset.tasks, chosen.tasks),
        seeds=union(preset.seeds, chosen.seeds),
    )


def with_choices(preset: Preset, **choices: Any) -> Preset:
    """`preset` with the command line's choices (None: keep the preset's), validated again."""
    changes = {
        k: tuple(v) if isinstance(v, list) else v for k, v in choices.items() if v is not None
    }
    try:
        return dataclasses.replace(preset, **changes)
    except LeaderboardError:
        raise
    except (TypeError, ValueError) as err:
        raise ConfigError(f"preset {preset.name}: {err}") from None


@dataclass(frozen=True)
class Job:
    """One run, `(entry, task, seed, budget, overrides)`, and the folder it writes."""

    entry: str
    agent: str
    task: str
    seed: int
    steps: int
    eval_every: int
    eval_episodes: int
    checkpoint_every: int
    threads: int
    gpus: float
    overrides: dict[str, Any]
    folder: Path
    video: bool = False
    final_eval_episodes: int | None = None  # the last evaluation's; None: eval_episodes

    @property
    def key(self) -> str:
        return f"{self.entry}/{self.task}/seed{self.seed}"

    @property
    def env_id(self) -> str:
        return ENV_ID_OF[self.task]

    def record(self) -> dict[str, Any] | None:
        """The job folder's `result.json`, or None; a corrupt one is a LeaderboardError (the
        error the leaderboard's command line reports), naming the file."""
        try:
            return read_job_record(self.folder / "result.json")
        except JobRecordError as err:
            raise LeaderboardError(
                f"{err}; restore it, or remove the job folder to rerun it"
            ) from None

    def evaluated(self) -> bool:
        """Finished at this budget, its last evaluation over the episodes asked for (a finished
        job short of its final episodes is not: run_job evaluates it again)."""
        from hwm_zoo.train import evaluated_enough

        record = self.record()
        finished = bool(record and record.get("finished") and record.get("steps") == self.steps)
        return finished and evaluated_enough(self.folder, self.final_eval_episodes)

    def done(self) -> bool:
        """Evaluated, and recorded when a video is asked for."""
        return self.evaluated() and (not self.video or (self.folder / "eval.mp4").is_file())


def job_overrides(preset: Preset, entry: Entry, task: str) -> dict[str, Any]:
    """The entry's settings for `task` with the preset's overrides, validated at each layer so
    that an error names the file (and key) it comes from."""
    cls = config_class(entry.agent)
    settings = entry.settings(task)
    from_dict(cls, settings, where=f"{entry.path} [{task}]")
    extra = dict(preset.overrides.get(entry.name, {}))
    if "seed" in settings or "seed" in extra:
        raise ConfigError(
            f"{entry.path} / preset {preset.name}: key 'seed': seeds come from "
            f"the preset's 'seeds', not from a config"
        )
    merged = {**settings, **extra}
    if "threads" in {f.name for f in dataclasses.fields(cls)}:
        merged.setdefault("threads", preset.threads_per_job)
    from_dict(cls, merged, where=f"preset {preset.name} overrides.{entry.name} [{task}]")
    return merged


def sweep_folder(preset: Preset, out: str | Path | None) -> Path:
    """The sweep's results folder: `out`, else `results/<preset>`."""
    return Path(out) if out is not None else Path("results") / preset.name


def plan_jobs(preset: Preset, out: str | Path) -> list[Job]:
    """Every job of the sweep, validated; a job folder holding a run with other settings is an
    error (rerunning it would mix two configurations in one curve)."""
    jobs = []
    for entry_name in preset.agents:
        entry = load_entry(entry_name)
        for task in preset.tasks:
            overrides = job_overrides(preset, entry, task)
            for seed in preset.seeds:
                job = Job(
                    entry_name,
                    entry.agent,
                    task,
                    seed,
                    steps=preset.value("steps", entry_name),
                    eval_every=preset.value("eval_every", entry_name),
                    eval_episodes=preset.value("eval_episodes", entry_name),
                    final_eval_episodes=preset.value("final_eval_episodes", entry_name),
                    checkpoint_every=preset.value("checkpoint_every", entry_name),
                    threads=preset.threads_per_job,
                    gpus=float(preset.value("gpus_per_job", entry_name)),
                    overrides=overrides,
                    folder=Path(out) / entry_name / task / f"seed{seed}",
                    video=preset.video,
                )
                record = job.record()
                wrong = record and job_mismatch(record, job.agent, job.env_id, seed, overrides)
                if wrong:
                    raise LeaderboardError(
                        f"{job.folder}: {wrong}; remove the folder or choose another --out"
                    )
                jobs.append(job)
    return jobs


def steps_text(n: float) -> str:
    """Steps as the table prints them: 300, 2.5k, 12.5k, 250k, 1.9M, 2M (a decimal below 100k,
    where checkpoints every 2.5k land on halves: 12.5k must not print as 12k)."""
    if n >= 1e6:
        return f"{n / 1e6:.1f}".removesuffix(".0") + "M"
    if n >= 1e3:
        return (f"{n / 1e3:.1f}".removesuffix(".0") if n < 1e5 else f"{n / 1e3:.0f}") + "k"
    return f"{n:.0f}"


def _per_entry_text(preset: Preset, key: str) -> str:
    """'50k', or '500 (tdmpc2, dreamerv3), 10k (ppo)' when the entries differ."""
    groups: dict[Any, list[str]] = {}
    for entry in preset.agents:
        groups.setdefault(preset.value(key, entry), []).append(entry)
    if len(groups) == 1:
        return steps_text(next(iter(groups)))
    return ", ".join(f"{steps_text(v)} ({', '.join(names)})" for v, names in groups.items())


def budget_text(preset: Preset) -> str:
    """The sweep's budget in plain words, printed before it runs and above the table."""
    seeds, threads = len(preset.seeds), preset.threads_per_job
    episodes = _per_entry_text(preset, "eval_episodes")
    final = _per_entry_text(preset, "final_eval_episodes")
    text = (
        f"{preset.name} preset: {seeds} seed{'s' * (seeds > 1)} "
        f"({', '.join(map(str, preset.seeds))}) on {', '.join(preset.tasks)}; env steps per "
        f"run: {_per_entry_text(preset, 'steps')}; evaluation every "
        f"{_per_entry_text(preset, 'eval_every')} steps over {episodes} "
        f"episode{'' if episodes == '1' else 's'}"
        f"{'' if final == episodes else f', the last one over {final}'}; {threads} torch "
        f"thread{'s' * (threads > 1)} per job."
    )
    return text + (f"\n{' '.join(preset.description.split())}" if preset.description else "")
