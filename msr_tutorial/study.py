"""Multi-batch studies: the paper's experiments as named lists of training runs.

`python -m msr_tutorial study uav --schedule short|long` runs Table 1's settings (DQN, Double
DQN, Dueling DQN, each without and with MSR at η = 2, 10 seeds, 5000 episodes) under one of two
ε schedules (`UAV_SCHEDULES`): one batch per algorithm, since the algorithm is one per batch.
Each part is its own resumable run in OUT/<schedule>/<part>/ (records, evaluations, config with
the exact command, checkpoints, models); a finished part is not retrained, so the study can be
run part by part (`--parts dqn`), side by side, and resumed after an interrupt.

Why two schedules: the paper's E_c is the first episode at which the training hit rate (ε-greedy,
last 100 episodes) reaches 0.8, so E_c cannot come before ε is low enough for an ε-greedy agent
to hit 80 %. Under `short` (ε over 30 000 steps, the preset) ε reaches its floor near episode 1200
and E_c follows it closely: the schedule, not learning, sets E_c. Under `long`, ε decays over
`UAV_SCHEDULES["long"]` steps, chosen on plain DQN alone (`data/uav_calibration/`) so that its
training E_c lands in the paper's range (≈ 3000–4500 episodes). Every UAV part also evaluates
every agent greedily (ε = 0) every `UAV_EVAL_EVERY` global steps on `UAV_EVAL_EPISODES` held-out
episodes (evals.csv.gz): a measure of learning speed that ε does not cap.

The UAV study also holds the ablation parts `dqn_terminal`, `double_terminal` and
`dueling_terminal`: the same seeds without MSR, but with the stored reward of every terminating
transition (r_a, r_b) multiplied by `UAV_TERMINAL_GAIN`, MSR's typical factor on them. They ask
whether MSR does more than scaling the terminal rewards.

`python -m msr_tutorial study lunar` runs §3.3 (Fig. 8–9) on LunarLander-v3 for the paper's 5000
episodes: part `dqn` is DQN without MSR, with η = 5 and with η = 1 on seeds 0–9; part `eta_sweep`
adds η = 2 and 10 on seeds 0–4 (no MSR and η = 5 on those seeds are part `dqn`'s agents: an
agent's run depends only on its seed). Every agent is evaluated greedily every
`LUNAR_EVAL_EVERY` global steps on `LUNAR_EVAL_EPISODES` held-out episodes, and a part
checkpoints every 250 000 global steps (Box2D runs resume through `envs.replayable`).

`python -m msr_tutorial study confirm` is the confirmatory study preregistered in
`data/confirm/PREREGISTRATION.md` (committed before any of its runs): the UAV study's six main
settings under the long schedule on fresh seeds 10–29 (parts `dueling`, `double`, `dqn`), and
LunarLander DQN without MSR and with η = 5 on seeds 10–19 for 2000 episodes (part `lunar`, the
window 1001–2000 in which the exploratory study saw MSR's agents hover). Its configs come from the
same functions as the exploratory studies' (`_uav`, `_lunar`), with only the seeds, the schedule
and the LunarLander budget changed. The parts are listed longest first, so that `--jobs` keeps
both cores busy to the end.

`python -m msr_tutorial study mechanism` asks why MSR delays greedy convergence (plan:
`data/mechanism/PLAN.md`, written before its runs): DQN on the UAV task, short schedule, fresh seeds
30–39, 2000 episodes, with MSR η = 2, terminal rewards ×1.55 and *all* rewards ×1.55 against the
baseline, under Adam at lr 1e-4 (the study's), Adam at lr 1.55e-4, and plain SGD at a learning rate
chosen on the baseline alone (parts `sgd_lr_*`, by the plan's rule: `MECHANISM_SGD_LR`). Adam is
invariant to the scale of the loss, SGD is not: if the reward-scale arms act like a learning-rate
change under Adam, the scale is the mechanism. `study uav_eta` is the η sweep and the step/terminal
decomposition on the same seeds (DQN and Dueling; DQN's baseline and η = 2 are the mechanism
study's `adam_msr` agents).

`python -m msr_tutorial study maze` is Fig. 6's η sweep (DQN without MSR and with η = 0.5, 1, 2,
4, 8 on seeds 0–9, 600 episodes) as a study: small enough to try `--engine ray` on (`cluster`).

Every study takes `seeds` and `episodes` overrides (a small version, or one chunk of a part's
seeds); `merge_chunks` assembles a part from finished chunks, byte for byte the part run whole.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from .checks import count
from .config import ALGOS, Config
from .runs import merge_chunks, train

__all__ = ["STUDIES", "SCHEDULES", "UAV_SCHEDULES", "UAV_TERMINAL_GAIN", "LUNAR_EVAL_EVERY", "LUNAR_EVAL_EPISODES",
           "CONFIRM_UAV_SEEDS", "CONFIRM_LUNAR_SEEDS", "CONFIRM_LUNAR_EPISODES", "MECHANISM_SEEDS",
           "MECHANISM_EPISODES", "MECHANISM_GAIN", "MECHANISM_SGD_LRS", "MECHANISM_SGD_LR", "terminal_gain",
           "study_parts", "part_configs", "part_folder", "run_study", "run_parts", "merge_study_chunks"]

UAV_SCHEDULES = {"short": 30_000, "long": 90_000}
"""ε decay steps (1 → 0.05, linear in global steps) of the UAV study's two schedules. `short` is
the `uav` preset's (fixed on plain DQN, 10 seeds × 1500 episodes: training E_c 1203–1326; on
the env with eq. 14's target term, 1244–1326).
`long` was chosen on plain DQN alone (10 seeds × 5000 episodes, `data/uav_calibration/`) between
two candidates, by the rule "the shortest candidate whose median training E_c lies in the paper's
≈ 3000–4500 episodes" (leaving MSR room to be slower within 5000), whose wording was first
committed together with the candidates' results (0dd7393): 60 000 steps gave a median of 2682
(2615–2864), 90 000 gave 4190 (3982–4300; the paper's DQN: 4085). It was fixed before the current
study's MSR runs, but after a first UAV study had already shown MSR's delay (notebook 04a)."""
UAV_EVAL_EVERY, UAV_EVAL_EPISODES = 2500, 50
"""The UAV study's greedy evaluation during training: every 2500 global steps, 50 held-out episodes."""

UAV_TERMINAL_GAIN = 1.55
"""MSR's (η = 2) typical factor r*/r on the UAV's terminal rewards: the median of
`terminal_gain("uav", 2.0)` (1.546), rounded. A test checks it against a fresh measurement."""


def terminal_gain(env: str = "uav", eta: float = 2.0, num_envs: int = 64, steps: int = 5000, seed: int = 0):
    """Median r*/r that MSR gives terminating transitions, measured under a uniform random policy.

    Runs `num_envs` copies of `env` for `steps` steps (`rollouts.rollout`, env i reset with seed
    `seed·num_envs + i`, finished envs restarted) and applies `msr_reward` to each terminal reward
    with the previous step's raw reward (none at an episode's first step). Returns (median,
    number of terminal transitions with a nonzero reward).
    """
    from .envs import make_env
    from .msr import msr_reward
    from .rollouts import rollout

    vec = make_env(env, num_envs)
    rng = np.random.default_rng(seed)
    try:
        episodes = rollout(vec, lambda obs, active: rng.integers(0, vec.single_action_space.n, num_envs),
                           range(seed * num_envs, (seed + 1) * num_envs), steps=steps)
    finally:
        vec.close()
    ends = [e.raw_rewards for e in episodes if e.terminated and e.raw_rewards[-1] != 0]
    if not ends:
        raise ValueError(f"no terminal transition with a nonzero reward in {steps} steps of {env!r}")
    r = np.array([x[-1] for x in ends])
    prev = np.array([x[-2] if len(x) > 1 else np.nan for x in ends])
    return float(np.median(msr_reward(r, prev, eta) / r)), len(r)


def _uav(algo: str) -> Config:
    return Config.for_env("uav", algo=algo, seeds=tuple(range(10)), msr=True, eta=(2.0,), baseline=True,
                          eval_every=UAV_EVAL_EVERY, eval_episodes=UAV_EVAL_EPISODES)


def _uav_terminal(algo: str) -> Config:
    return Config.for_env("uav", algo=algo, seeds=tuple(range(10)), terminal_scale=UAV_TERMINAL_GAIN,
                          eval_every=UAV_EVAL_EVERY, eval_episodes=UAV_EVAL_EPISODES)


LUNAR_EVAL_EVERY, LUNAR_EVAL_EPISODES = 50_000, 20
"""The LunarLander study's greedy evaluation during training: every 50000 global steps, 20 held-out episodes."""


def _lunar(seeds, eta, baseline: bool, **overrides) -> Config:
    return Config.for_env("lunar", seeds=tuple(seeds), msr=True, eta=tuple(eta), baseline=baseline,
                          eval_every=LUNAR_EVAL_EVERY, eval_episodes=LUNAR_EVAL_EPISODES, **overrides)


def _lunar_dqn() -> Config:
    return _lunar(range(10), (5.0, 1.0), True)


def _lunar_sweep() -> Config:
    return _lunar(range(5), (2.0, 10.0), False)


CONFIRM_UAV_SEEDS, CONFIRM_LUNAR_SEEDS, CONFIRM_LUNAR_EPISODES = tuple(range(10, 30)), tuple(range(10, 20)), 2000
"""The confirmatory study's fresh seeds (every earlier study used seeds 0–9) and LunarLander budget."""


def _confirm_uav(algo: str) -> Config:
    return replace(_uav(algo), seeds=CONFIRM_UAV_SEEDS, eps_decay_steps=UAV_SCHEDULES["long"])


def _confirm_lunar() -> Config:
    return _lunar(CONFIRM_LUNAR_SEEDS, (5.0,), True, episodes=CONFIRM_LUNAR_EPISODES)


def _maze_sweep() -> Config:
    return Config(env="maze", algo="dqn", seeds=tuple(range(10)), msr=True, eta=(0.5, 1.0, 2.0, 4.0, 8.0),
                  baseline=True, episodes=600)


MECHANISM_SEEDS, MECHANISM_EPISODES, MECHANISM_GAIN = tuple(range(30, 40)), 2000, UAV_TERMINAL_GAIN
"""The mechanism study's and the UAV η sweep's seeds (no earlier study used 30–39), episodes, and
the reward factor of its scaling arms (MSR's typical factor on the terminal rewards)."""
MECHANISM_SGD_LRS = (1e-3, 3e-3, 1e-2, 3e-2, 1e-1)
"""The candidate SGD learning rates, each a baseline-only part `sgd_lr_<lr>` (`data/mechanism/PLAN.md`)."""
MECHANISM_SGD_LR = 0.01
"""The SGD learning rate chosen from the `sgd_lr_*` parts by the plan's rule (`analysis.sgd_lr_choice`
on data/mechanism: median greedy E_c 35 000, 16 250, 11 250, 26 250 global steps for lr 1e-3 to
3e-2; at 1e-1 all 10 agents censored). Set only after those parts ran; the SGD arms ran after."""


def _mechanism(algo: str = "dqn", **overrides) -> Config:
    """The short-schedule UAV config of the mechanism study and the η sweep (seeds 30–39, 2000 episodes)."""
    return replace(_uav(algo), **{"seeds": MECHANISM_SEEDS, "episodes": MECHANISM_EPISODES, "msr": False,
                                  "baseline": False, **overrides})


def _mechanism_parts() -> dict:
    optimizers = {"adam": {}, "adam_lr155": {"lr": 1e-4 * MECHANISM_GAIN}}
    if MECHANISM_SGD_LR is not None:
        optimizers["sgd"] = {"optimizer": "sgd", "lr": MECHANISM_SGD_LR}
    parts = {}
    for name, opt in optimizers.items():
        parts[f"{name}_msr"] = lambda o=opt: _mechanism(msr=True, eta=(2.0,), baseline=True, **o)
        parts[f"{name}_terminal"] = lambda o=opt: _mechanism(terminal_scale=MECHANISM_GAIN, **o)
        parts[f"{name}_scaled"] = lambda o=opt: _mechanism(reward_scale=MECHANISM_GAIN, **o)
    for lr in MECHANISM_SGD_LRS:
        parts[f"sgd_lr_{lr:g}"] = lambda lr=lr: _mechanism(optimizer="sgd", lr=lr)
    return parts


def _uav_eta_parts() -> dict:
    parts = {}
    for algo in ("dueling", "dqn"):  # the larger network first
        etas = (0.5, 1.0, 5.0, 10.0) if algo == "dqn" else (0.5, 1.0, 2.0, 5.0, 10.0)  # DQN's 2: `adam_msr`
        parts[f"{algo}_eta"] = lambda a=algo, e=etas: _mechanism(a, msr=True, eta=e, baseline=a != "dqn")
        for where in ("steps", "terminal"):
            parts[f"{algo}_{where}_only"] = lambda a=algo, w=where: _mechanism(a, msr=True, eta=(2.0,), msr_on=w)
    return parts


STUDIES = {
    "maze": {"eta_sweep": _maze_sweep},
    "uav": {**{algo: (lambda a=algo: _uav(a)) for algo in ALGOS},
            **{f"{algo}_terminal": (lambda a=algo: _uav_terminal(a)) for algo in ALGOS}},
    "lunar": {"dqn": _lunar_dqn, "eta_sweep": _lunar_sweep},
    "confirm": {"lunar": _confirm_lunar, **{algo: (lambda a=algo: _confirm_uav(a)) for algo in reversed(ALGOS)}},
    "mechanism": _mechanism_parts(),
    "uav_eta": _uav_eta_parts(),
}
"""{study: {part: () -> Config}}."""

SCHEDULES = {"uav": {name: {"eps_decay_steps": steps} for name, steps in UAV_SCHEDULES.items()}}
"""{study: {schedule: Config overrides}}: a study listed here runs under one named schedule
(the first is the default), into OUT/<schedule>/<part>/."""


def study_parts(name: str, schedule: str | None = None) -> dict:
    """{part: Config} of study `name` (under `schedule`, for a study with schedules)."""
    if name not in STUDIES:
        raise ValueError(f"study must be one of {sorted(STUDIES)}, got {name!r}")
    schedules = SCHEDULES.get(name, {})
    if schedule is not None and schedule not in schedules:
        raise ValueError(f"schedule must be one of {list(schedules)} for study {name!r}, got {schedule!r}"
                         if schedules else f"study {name!r} has no schedules: leave out schedule (--schedule)")
    overrides = schedules[schedule or next(iter(schedules))] if schedules else {}
    return {part: replace(make(), **overrides) for part, make in STUDIES[name].items()}


def part_configs(name: str, schedule: str | None = None, parts=None, **overrides) -> dict:
    """{part: Config} of the named `parts` of study `name` (None: all), with `overrides` (seeds,
    episodes, checkpoint_every; a None value: the study's own) applied to every part."""
    all_parts = study_parts(name, schedule)
    parts = list(all_parts) if not parts else list(parts)
    unknown = [p for p in parts if p not in all_parts]
    if unknown:
        raise ValueError(f"parts must be among {list(all_parts)}, got {unknown}")
    given = {k: v for k, v in overrides.items() if v is not None}
    return {part: replace(all_parts[part], **given) for part in parts}


def part_folder(name: str, schedule: str | None, part: str) -> Path:
    """Where study `name` writes `part`, relative to its OUT: <part>, or <schedule>/<part> for a
    study with schedules."""
    return Path(schedule or next(iter(SCHEDULES[name]))) / part if name in SCHEDULES else Path(part)


def run_study(name: str, out: str | os.PathLike, parts=None, progress: bool = True, command: str | None = None,
              eval_episodes: int = 100, schedule: str | None = None, seeds=None, episodes: int | None = None,
              checkpoint_every: int | None = None, callbacks=()):
    """Run (or resume) the parts of a study into OUT/<part>/ (OUT/<schedule>/<part>/ for a study
    with schedules; `schedule` None: its first); returns {part: record table}.

    After training, each agent's final greedy policy is evaluated on `eval_episodes` fresh
    episodes (the same env seeds for every agent) into OUT/<part>/greedy_eval.csv.gz, unless
    that file exists already with that many episodes; 0 skips the evaluation. `seeds` and
    `episodes` (None: the study's own) override every part's, for a small version of a study or
    one chunk of its seeds (an agent's run depends only on its seed); so does `checkpoint_every`,
    which does not change results. `callbacks` go to `train`.
    """
    from .locks import exclusive

    count(eval_episodes, "eval_episodes", 0)
    configs = part_configs(name, schedule, parts, seeds=seeds, episodes=episodes, checkpoint_every=checkpoint_every)
    with exclusive(out, "the study folder (--out)"):  # one study command at a time (each part is locked too)
        return run_parts(name, out, schedule, configs, progress, command, eval_episodes, callbacks)


def run_parts(name, out, schedule, configs: dict, progress, command, eval_episodes, callbacks) -> dict:
    """`run_study`'s parts {part: Config}, one after another, into OUT, whose lock the caller holds
    (`run_study`, or `jobs.run_study_jobs` for the processes it starts)."""
    tables = {}
    for part, config in configs.items():
        out_dir = Path(out) / part_folder(name, schedule, part)
        tables[part] = train(config, out_dir, resume=True, progress=progress, command=command, callbacks=callbacks,
                             model_dir=out_dir / "models", records_file="records.csv.gz")
        eval_file = out_dir / "greedy_eval.csv.gz"
        if eval_episodes and eval_file.exists():
            from .evaluate import read_eval
            done = read_eval(eval_file)["eval_episode"]
            if done.empty or done.max() != eval_episodes:
                eval_file.unlink()  # made with another episode count: redo it
        if eval_episodes and not eval_file.exists():
            from .evaluate import evaluate_models, write_eval
            agents = tables[part]["agent"].unique()
            write_eval(eval_file, evaluate_models([out_dir / "models" / f"{a}.pt" for a in agents], eval_episodes))
    return tables


def merge_study_chunks(name: str, out: str | os.PathLike, part: str, chunk_roots, schedule: str | None = None,
                       command: str | None = None, seeds=None, episodes: int | None = None) -> Path:
    """`merge_chunks` for a part of a named study: the chunks are ROOT/<part>/ (ROOT/<schedule>/<part>/
    for a study with schedules) of each of `chunk_roots` (the `--out` of `study NAME --parts PART
    --seeds ...` runs); the merged part goes where the study writes it. `seeds` and `episodes`
    override the part's as in `run_study`. Returns its folder."""
    from .locks import exclusive

    config = part_configs(name, schedule, [part], seeds=seeds, episodes=episodes)[part]
    sub = part_folder(name, schedule, part)
    chunks = [Path(root) / sub for root in chunk_roots]
    with exclusive(out, "the study folder (--out)"):  # not while a study command writes there
        missing = [str(c) for c in chunks if not (c / "config.json").is_file()]
        if missing:
            raise FileNotFoundError(f"no finished chunk run in {', '.join(missing)}: run `study {name} --parts "
                                    f"{part} --seeds ... --out ROOT` for each chunk first, or check the folders")
        return merge_chunks(chunks, Path(out) / sub, config, command)


