"""Standard RL baselines on the paper's navigation task, CleanRL-like.

    .venv/bin/python experiments/rl_baseline.py [--arms all] [--steps 22000] [--seeds 10]
        [--long-seeds 5] [--n-envs 8] [--eval-steps 2000] [--jobs 2] [--out outputs/rl]
        [--force]

Each arm of :data:`PLAN` trains a stable-baselines3 agent on ``neffer/Navigation-v0`` (CS or
pattern observations, reflexes on, the env's task reward ``target_reward * target_found -
collision_penalty * collision`` with the defaults 1 and 1, no DRF; docs/envs.md) for
``budget x --steps`` robot iterations, ``--steps`` being the paper's protocol (~2000 phase-1
iterations until 100 RF updates + 20000 phase-2 iterations = 22000):

* PPO with continuous actions (``action="normalized"``), DQN with discrete turns
  (``action="discrete"``), a uniform random policy (the normalized Box) as the floor;
* ``--n-envs`` robots in lockstep: the arms on the training arena use the vector env
  (``NavigationVectorEnv``, one ``WorldBatch`` and one batched settle per step, behind a
  stable-baselines3 ``VecEnv`` adapter); the arm trained for generalisation
  (``layouts="random"``: every episode a new ``random_layout`` and a random start pose) uses
  ``--n-envs`` single envs in a ``DummyVecEnv``, since the vector env's rows share one layout;
* robot k of a run with seed s is seeded ``s * n_envs + k``, so no two runs share a robot.

Each trained policy is then frozen (deterministic actions) and run for one ``--eval-steps``
episode on each arena from the layout's start pose, reflexes on: the evaluation of the paper's
learner. PPO's policy is also evaluated with its actions sampled (``sampled`` in the summary,
torch seeded with the run's seed per arena): a Gaussian policy's mean action is not what it
was trained with, and its deterministic evaluation can lose what the sampled one finds. A
finished PPO run without it gets it from its ``model.zip`` on the next sweep. Counts match
``neffer.protocol.records.Records``: ``collisions`` is the number of iterations whose reading
had a contact sensor firing, ``targets`` the number of iterations where
a target was found, per 1000 iterations (here read from the env's ``info`` after each step, the
result of that step's action; the protocol counts the reading at the start of each iteration,
so the two windows differ by one iteration at each end).

One ``<out>/runs/<arm>_seed<k>/summary.json`` (and ``model.zip``) per run, written when the run
ends; a run with a summary is skipped unless ``--force`` (an interrupted sweep resumes). The
table printed at the end (and the RL section of ``docs/comparison.md``, ``make compare``) gives
mean ± sd and the interquartile mean with a 95% stratified-bootstrap interval (the RL field's
report, as ``rliable`` computes it; ``experiments/_stats.py``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from _stats import ms_iqm

ALGOS = ("ppo", "dqn", "random")
OBSERVATIONS = ("cs", "pattern")
ARENAS = ("training", "heldout_easy", "heldout_hard")
MEASURES = ("targets_per_1000", "collisions_per_1000")
ACTION = {"ppo": "normalized", "dqn": "discrete", "random": "normalized"}
"""The env's ``action`` option per algorithm (random: uniform over the same Box as PPO)."""


@dataclass(frozen=True)
class Arm:
    """One training setup: algorithm, observation, budget (multiple of ``--steps``) and the
    training layouts (``fixed``: the training arena from its start pose, as the paper's robot;
    ``random``: a new random layout and start pose every episode)."""

    algo: str
    obs: str = "cs"
    budget: int = 1
    layouts: str = "fixed"

    @property
    def name(self) -> str:
        tail = "_random_layouts" if self.layouts == "random" else ""
        return f"{self.algo}_{self.obs}_{self.budget}x{tail}"


PLAN: tuple[Arm, ...] = (
    *(Arm(a, o, 1) for o in OBSERVATIONS for a in ("ppo", "dqn")),
    Arm("random"),
    *(Arm(a, o, 10) for o in OBSERVATIONS for a in ("ppo", "dqn")),
    *(Arm(a, "cs", 10, "random") for a in ("ppo", "dqn")),
)
"""The arms of ``make rl``: PPO and DQN on both observations at the paper's budget and at
10x it, the random floor, and PPO and DQN at 10x trained on random layouts (CS)."""
ARMS = {arm.name: arm for arm in PLAN}


# ---------------------------------------------------------------------------- arguments
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--arms", default="all",
                   help=f"comma-separated arms, from {list(ARMS)}, or 'all'")
    p.add_argument("--steps", type=int, default=22000,
                   help="the paper's budget of training robot iterations (env steps); an arm "
                        "trains for its budget times this")
    p.add_argument("--seeds", type=int, default=10,
                   help="seeds of the arms at the paper's budget, run as first..first+N-1")
    p.add_argument("--long-seeds", type=int, default=5,
                   help="seeds of the arms at a larger budget")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed")
    p.add_argument("--n-envs", type=int, default=8, help="robots in lockstep per run")
    p.add_argument("--eval-steps", type=int, default=2000,
                   help="iterations of the frozen evaluation, one episode per arena")
    p.add_argument("--train-episode-steps", type=int, default=1000,
                   help="training episode length (each restarts at the start pose)")
    p.add_argument("--curve-window", type=int, default=1000,
                   help="training steps per point of the learning curve")
    p.add_argument("--ppo-n-steps", type=int, default=250,
                   help="PPO rollout length per robot (x --n-envs = 2000 divides 22000)")
    p.add_argument("--ppo-batch-size", type=int, default=100,
                   help="PPO minibatch size (divides the rollout)")
    p.add_argument("--dqn-target-update", type=int, default=1000,
                   help="DQN target network update interval in steps (SB3's 10000 would "
                        "update only twice in 22000 steps)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (one run each)")
    p.add_argument("--out", type=Path, default=Path("outputs/rl"), help="output folder")
    p.add_argument("--force", action="store_true",
                   help="rerun runs that already have a summary.json")
    p.add_argument("--suite", default="light",
                   help="the eval suite (conf/eval) every trained policy is evaluated on, "
                        "beside a reflex-only control and the designed robot: "
                        "evaluation.json per run (none: no suite evaluation)")
    p.add_argument("--suite-overrides", nargs="*", default=[],
                   help="overrides of the suite (eval.iterations=200 eval.starts=1 ...)")
    args = p.parse_args(argv)
    names = list(ARMS) if args.arms == "all" else [a.strip() for a in args.arms.split(",")
                                                    if a.strip()]
    bad = [a for a in names if a not in ARMS]
    if bad:
        p.error(f"--arms: unknown {bad}, allowed {list(ARMS)} or 'all'")
    args.arms = [ARMS[a] for a in names]
    for name in ("steps", "seeds", "long_seeds", "n_envs", "eval_steps", "jobs"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    return args


# ---------------------------------------------------------------------------- envs
def make_env(arena: str, arm: Arm, max_episode_steps: int, **options: Any):
    import gymnasium

    import neffer.envs  # noqa: F401  (registers neffer/Navigation-v0)

    return gymnasium.make("neffer/Navigation-v0", arena=arena, observation=arm.obs,
                          action=ACTION[arm.algo], reflexes=True,
                          max_episode_steps=max_episode_steps, **options)


def sb3_vector_env(arm: Arm, n: int, episode_steps: int):
    """``n`` robots on the training arena as a stable-baselines3 ``VecEnv``: the vector env
    with SB3's conventions (same-step reset at the time limit, ``terminal_observation`` and
    ``TimeLimit.truncated`` in the infos, one info dict per robot)."""
    from stable_baselines3.common.vec_env import VecEnv

    from neffer.envs import NavigationVectorEnv

    class NavigationSB3VecEnv(VecEnv):
        def __init__(self) -> None:
            self.venv = NavigationVectorEnv(n, max_episode_steps=None, arena="training",
                                            observation=arm.obs, action=ACTION[arm.algo])
            super().__init__(n, self.venv.single_observation_space,
                             self.venv.single_action_space)
            self._elapsed = np.zeros(n, dtype=np.int64)
            self._actions: np.ndarray | None = None

        def reset(self):
            seed = self._seeds[0] if self._seeds else None  # robot k: seed + k
            obs, _ = self.venv.reset(seed=seed)
            self._reset_seeds()
            self._elapsed[:] = 0
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            obs, rewards, _, _, info = self.venv.step(self._actions)
            self._elapsed += 1
            done = self._elapsed >= episode_steps
            infos = [{"target_found": bool(f), "collision": bool(c)}
                     for f, c in zip(info["target_found"], info["collision"], strict=True)]
            if done.any():
                for i in np.flatnonzero(done):
                    infos[i]["terminal_observation"] = obs[i].copy()
                    infos[i]["TimeLimit.truncated"] = True
                first, _ = self.venv.reset(options={"reset_mask": done})
                obs = np.where(done.reshape((-1,) + (1,) * (obs.ndim - 1)), first, obs)
                self._elapsed[done] = 0
            return obs, rewards.astype(np.float32), done, infos

        def close(self) -> None:
            self.venv.close()

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

        def set_attr(self, attr_name, value, indices=None) -> None:
            setattr(self.venv, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            raise NotImplementedError("the navigation vector env has no per-robot methods")

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._get_indices(indices))

    return NavigationSB3VecEnv()


def training_env(arm: Arm, args: argparse.Namespace):
    """The SB3 ``VecEnv`` an arm trains on (see the module docstring)."""
    if arm.layouts == "fixed":
        return sb3_vector_env(arm, args.n_envs, args.train_episode_steps)
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    return DummyVecEnv([lambda: Monitor(make_env("training", arm, args.train_episode_steps,
                                                 layouts="random", start="random"))
                        for _ in range(args.n_envs)])


# ---------------------------------------------------------------------------- evaluation
class RandomModel:
    """The random floor as a model: uniform actions over the arm's action space, from its
    own generator (one draw per robot and call, so not per-robot streams: the random arm's
    robots do not meet the control's noise)."""

    def __init__(self, space, seed: int) -> None:
        self.space, self.rng = space, np.random.default_rng(seed)

    def predict(self, obs, deterministic: bool = True):
        b = len(obs)
        low, high = self.space.low, self.space.high
        return self.rng.uniform(low, high, size=(b, *low.shape)).astype(np.float32), None


def suite_evaluation(model, arm: Arm, seed: int, suite: str, run_dir: Path,
                     overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The frozen policy on the ``suite`` (``neffer.envs.ModelPolicy``, deterministic
    actions) beside a reflex-only control and the designed robot of the same seed, on the same
    episodes, as the experiment's robots are (``neffer.evaluation``): ``evaluation.json`` and
    ``evaluation_paths.png`` in ``run_dir``; returns the report's summary."""
    from neffer.config import build, compose_config
    from neffer.envs import NavigationOptions, model_agents
    from neffer.evaluation import Entrant, run_suite
    from neffer.evaluation.trained import report, shown_episodes, suite_episodes, write_outputs

    parts = build(compose_config(f"eval={suite}", *overrides))
    options = NavigationOptions(observation=arm.obs, action=ACTION[arm.algo])
    episodes = suite_episodes(parts)
    entrants = [Entrant(arm.name, seed, 0, "model"), Entrant("control", seed, 0, None),
                Entrant("designed", seed, 0, "designed")]
    shown = shown_episodes(episodes)
    index = {id(ep): e for e, ep in enumerate(episodes)}
    ev = run_suite(model_agents(model, options, parts.designed), entrants, episodes,
                   options.world, keep_paths=lambda i, ep: index[id(ep)] in shown)
    rep = report(ev, parts.suite)
    write_outputs(run_dir, ev, rep, options.world)
    return {"suite": suite, "by_level": rep["by_level"]}


def rates(targets: int, collisions: int, n: int) -> tuple[float, float]:
    """Per 1000 iterations, as ``neffer.protocol.records.Records.segment``."""
    per = 1000.0 / n if n else float("nan")
    return targets * per, collisions * per


def evaluate(policy, arm: Arm, arena: str, steps: int, seed: int) -> dict[str, Any]:
    """One ``steps``-iteration episode from the layout start; ``policy(obs) -> action``."""
    env = make_env(arena, arm, max_episode_steps=steps)
    obs, _ = env.reset(seed=seed)
    targets = collisions = n = 0
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        n += 1
        targets += bool(info["target_found"])
        collisions += bool(info["collision"])
        if terminated or truncated:
            break
    env.close()
    t, c = rates(targets, collisions, n)
    return {"iterations": n, "targets_per_1000": t, "collisions_per_1000": c}


def curve_callback(window: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        """Targets and collisions per 1000 training steps in windows of ``window`` steps."""

        def __init__(self) -> None:
            super().__init__()
            self.points: list[list[float]] = []
            self.n = self.targets = self.collisions = 0

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                self.n += 1
                self.targets += bool(info["target_found"])
                self.collisions += bool(info["collision"])
            if self.n >= window:
                self._emit()
            return True

        def _on_training_end(self) -> None:
            if self.n:
                self._emit()

        def _emit(self) -> None:
            t, c = rates(self.targets, self.collisions, self.n)
            self.points.append([int(self.num_timesteps), t, c])
            self.n = self.targets = self.collisions = 0

    return Curve()


# ---------------------------------------------------------------------------- one run
def run_one(arm: Arm, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    run_dir = args.out / "runs" / f"{arm.name}_seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    steps = arm.budget * args.steps
    start = time.perf_counter()

    # 1. train (random: nothing to train)
    curve: list[list[float]] = []
    train_steps = 0
    if arm.algo == "random":
        space = make_env("training", arm, 1).action_space
        space.seed(seed)

        def policy(obs):
            return space.sample()
        model = RandomModel(space, seed)
    else:
        from stable_baselines3 import DQN, PPO

        venv = training_env(arm, args)
        if arm.algo == "ppo":
            model = PPO("MlpPolicy", venv, n_steps=args.ppo_n_steps,
                        batch_size=args.ppo_batch_size, seed=seed, device="cpu", verbose=0)
        else:  # one gradient step per 4 transitions, as SB3's default for one env
            model = DQN("MlpPolicy", venv, buffer_size=max(steps, 1),
                        train_freq=1, gradient_steps=max(1, args.n_envs // 4),
                        target_update_interval=args.dqn_target_update, seed=seed,
                        device="cpu", verbose=0)
        venv.seed(seed * args.n_envs)  # robot k of the run: seed * n_envs + k
        cb = curve_callback(args.curve_window)
        model.learn(total_timesteps=steps, callback=cb, progress_bar=False)
        curve, train_steps = cb.points, int(model.num_timesteps)
        model.save(run_dir / "model.zip")
        venv.close()

        def policy(obs):
            return model.predict(obs, deterministic=True)[0]
    train_s = time.perf_counter() - start

    # 2. evaluate frozen on every arena (PPO also with sampled actions)
    evals = {f"eval_{arena}": evaluate(policy, arm, arena, args.eval_steps, seed)
             for arena in ARENAS}
    sampled = sampled_evals(model, arm, seed, args) if arm.algo == "ppo" else None
    evaluated = (suite_evaluation(model, arm, seed, args.suite, run_dir, args.suite_overrides)
                 if args.suite != "none" else None)

    # 3. write the summary
    summary = {"arm": arm.name, "algo": arm.algo, "obs": arm.obs, "budget": arm.budget,
               "layouts": arm.layouts, "seed": seed, "n_envs": args.n_envs,
               "train_steps": train_steps, "train_time_s": train_s,
               "wall_time_s": time.perf_counter() - start, **evals, "curve": curve}
    if sampled is not None:
        summary["sampled"] = sampled
    if evaluated is not None:
        summary["evaluation"] = evaluated
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def add_suite(arm: Arm, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """A finished run's suite evaluation, from its ``model.zip`` (the random arm: its seed);
    the summary is rewritten with it."""
    import torch

    torch.set_num_threads(1)
    run_dir = args.out / "runs" / f"{arm.name}_seed{seed}"
    summary = json.loads((run_dir / "summary.json").read_text())
    if arm.algo == "random":
        model = RandomModel(make_env("training", arm, 1).action_space, seed)
    else:
        from stable_baselines3 import DQN, PPO

        model = {"ppo": PPO, "dqn": DQN}[arm.algo].load(run_dir / "model.zip", device="cpu")
    summary["evaluation"] = suite_evaluation(model, arm, seed, args.suite, run_dir,
                                             args.suite_overrides)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def sampled_evals(model, arm: Arm, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """PPO's frozen evaluation with its actions sampled from the policy (torch seeded with
    ``seed`` before each arena)."""
    import torch

    out = {}
    for arena in ARENAS:
        torch.manual_seed(seed)
        out[f"eval_{arena}"] = evaluate(lambda obs: model.predict(obs, deterministic=False)[0],
                                        arm, arena, args.eval_steps, seed)
    return out


def add_sampled(arm: Arm, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """A finished PPO run's ``sampled`` evaluation, from its ``model.zip``; the summary is
    rewritten with it."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    run_dir = args.out / "runs" / f"{arm.name}_seed{seed}"
    summary = json.loads((run_dir / "summary.json").read_text())
    model = PPO.load(run_dir / "model.zip", device="cpu")
    summary["sampled"] = sampled_evals(model, arm, seed, args)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


# ---------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    args = parse_args(argv)

    # 1. the runs to do (resume: skip those with a summary)
    todo, done, backfill, unevaluated = [], [], [], []
    for arm in args.arms:
        n = args.seeds if arm.budget == 1 else args.long_seeds
        for seed in range(args.first_seed, args.first_seed + n):
            path = args.out / "runs" / f"{arm.name}_seed{seed}" / "summary.json"
            if path.exists() and not args.force:
                s = json.loads(path.read_text())
                if arm.algo == "ppo" and "sampled" not in s:
                    backfill.append((arm, seed))
                elif args.suite != "none" and not (path.parent / "evaluation.json").exists():
                    unevaluated.append((arm, seed))
                else:
                    done.append(s)
            else:
                todo.append((arm, seed))
    todo.sort(key=lambda t: -t[0].budget)  # the long runs first: the pool ends level
    print(f"{len(todo)} runs to do, {len(done) + len(backfill)} already done "
          f"({len(backfill)} to evaluate with sampled actions), in {args.out}", flush=True)

    # 2. run them (in --jobs worker processes)
    start = time.perf_counter()
    jobs = ([(run_one, a, s) for a, s in todo] + [(add_sampled, a, s) for a, s in backfill]
            + [(add_suite, a, s) for a, s in unevaluated])
    if args.jobs <= 1 or len(jobs) <= 1:
        results = [fn(a, s, args) for fn, a, s in jobs]
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
            futures = [pool.submit(fn, a, s, args) for fn, a, s in jobs]
            results = []
            for (_, a, s), f in zip(jobs, futures, strict=True):
                results.append(f.result())
                print(f"{a.name} seed {s}: {results[-1]['wall_time_s']:.1f} s", flush=True)
    print(f"sweep wall time {time.perf_counter() - start:.1f} s")

    # 3. the table
    summaries = done + results
    print("\n".join(table(summaries)))
    return summaries


def table(summaries: list[dict[str, Any]]) -> list[str]:
    """Markdown: per arm and arena, targets and collisions per 1000 as mean ± sd and IQM
    [95% stratified-bootstrap CI] over seeds."""
    lines = ["| arm | seeds | " + " | ".join(f"{a}: {m.split('_per')[0]}" for a in ARENAS
                                             for m in MEASURES) + " |",
             "|---|---:|" + "---:|" * (2 * len(ARENAS))]
    for arm in PLAN:
        rows = [s for s in summaries if s.get("arm") == arm.name]
        if not rows:
            continue
        cells = []
        for arena in ARENAS:
            for key in MEASURES:
                cells.append(ms_iqm([r[f"eval_{arena}"][key] for r in rows]))
        lines.append(f"| {arm.name} | {len(rows)} | " + " | ".join(cells) + " |")
        sampled = [r["sampled"] for r in rows if "sampled" in r]
        if sampled:
            lines.append(f"| {arm.name}, sampled actions | {len(sampled)} | " + " | ".join(
                ms_iqm([r[f"eval_{arena}"][key] for r in sampled]) for arena in ARENAS
                for key in MEASURES) + " |")
    return lines


if __name__ == "__main__":
    main()
