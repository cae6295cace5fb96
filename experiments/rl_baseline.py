"""Standard RL baselines on the paper's navigation task, CleanRL-like.

    .venv/bin/python experiments/rl_baseline.py [--algos ppo,dqn,random] [--steps 22000]
        [--seeds 10] [--eval-steps 2000] [--jobs 2] [--out outputs/rl] [--force]

stable-baselines3 PPO (continuous actions, ``action="normalized"``) and DQN (discrete turns,
``action="discrete"``) train on ``neffer/Navigation-v0`` (arena ``training``, CS observations,
reflexes on, the env's task reward: ``target_reward * target_found - collision_penalty *
collision`` with the env's defaults 1 and 1, no DRF) for as many robot iterations as the
paper's protocol (~2000 phase-1 iterations until 100 RF updates + 20000 phase-2 iterations =
22000). Each trained policy is then frozen (deterministic actions) and run for one
``--eval-steps`` episode on each arena from the layout's start pose, reflexes on, as in the
paper's evaluation. A uniform random policy (the normalized Box) is evaluated the same way.

Counts match ``neffer.protocol.records.Records``: ``collisions`` is the number of iterations
whose reading had any contact sensor firing, ``targets`` the number of iterations where a target was
found, each divided by the iterations and times 1000. Here they are read from the env's
``info["collision"]`` / ``info["target_found"]`` after each step (the result of that step's
action; the protocol counts the reading at the start of each iteration, i.e. the result of the
previous action, so the two windows differ by one iteration at each end).

One ``<out>/runs/<algo>_seed<k>/summary.json`` (and ``model.zip``) per run; a run with a
summary is skipped unless ``--force``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ALGOS = ("ppo", "dqn", "random")
ARENAS = ("training", "heldout_easy", "heldout_hard")
ACTION = {"ppo": "normalized", "dqn": "discrete", "random": "normalized"}
"""The env's ``action`` option per algorithm (random: uniform over the same Box as PPO)."""


# ---------------------------------------------------------------------------- arguments
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--algos", default="ppo,dqn,random",
                   help="comma-separated algorithms to run, from ppo, dqn, random")
    p.add_argument("--steps", type=int, default=22000,
                   help="training robot iterations (env steps) per run; the paper's protocol: "
                        "~2000 phase-1 + 20000 phase-2 iterations")
    p.add_argument("--seeds", type=int, default=10, help="number of seeds, run as 0..N-1")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed")
    p.add_argument("--eval-steps", type=int, default=2000,
                   help="iterations of the frozen evaluation, one episode per arena")
    p.add_argument("--train-episode-steps", type=int, default=1000,
                   help="TimeLimit of the training episodes (each restarts at the layout start)")
    p.add_argument("--curve-window", type=int, default=1000,
                   help="training steps per point of the learning curve")
    p.add_argument("--ppo-n-steps", type=int, default=2000,
                   help="PPO rollout length (2000 divides 22000: exactly --steps iterations)")
    p.add_argument("--ppo-batch-size", type=int, default=50,
                   help="PPO minibatch size (divides the rollout)")
    p.add_argument("--dqn-target-update", type=int, default=1000,
                   help="DQN target network update interval in steps (SB3's 10000 would "
                        "update only twice in 22000 steps)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (one run each)")
    p.add_argument("--out", type=Path, default=Path("outputs/rl"), help="output folder")
    p.add_argument("--force", action="store_true",
                   help="rerun runs that already have a summary.json")
    args = p.parse_args(argv)
    args.algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    bad = [a for a in args.algos if a not in ALGOS]
    if bad:
        p.error(f"--algos: unknown {bad}, allowed {list(ALGOS)}")
    return args


# ---------------------------------------------------------------------------- helpers
def make_env(arena: str, action: str, max_episode_steps: int):
    import gymnasium

    import neffer.envs  # noqa: F401  (registers neffer/Navigation-v0)

    return gymnasium.make("neffer/Navigation-v0", arena=arena, observation="cs", action=action,
                          reflexes=True, start="layout", max_episode_steps=max_episode_steps)


def rates(targets: int, collisions: int, n: int) -> tuple[float, float]:
    """Per 1000 iterations, as ``neffer.protocol.records.Records.segment``."""
    per = 1000.0 / n if n else float("nan")
    return targets * per, collisions * per


def evaluate(policy, action: str, arena: str, steps: int, seed: int) -> dict[str, Any]:
    """One ``steps``-iteration episode from the layout start; ``policy(obs) -> action``."""
    env = make_env(arena, action, max_episode_steps=steps)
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
def run_one(algo: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    run_dir = args.out / "runs" / f"{algo}_seed{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    action = ACTION[algo]
    start = time.perf_counter()

    # 1. train (random: nothing to train)
    curve: list[list[float]] = []
    train_steps = 0
    if algo == "random":
        space = make_env("training", action, 1).action_space
        space.seed(seed)

        def policy(obs):
            return space.sample()
    else:
        from stable_baselines3 import DQN, PPO
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        venv = DummyVecEnv([lambda: Monitor(make_env("training", action,
                                                     args.train_episode_steps))])
        if algo == "ppo":
            model = PPO("MlpPolicy", venv, n_steps=args.ppo_n_steps,
                        batch_size=args.ppo_batch_size, seed=seed, device="cpu", verbose=0)
        else:
            model = DQN("MlpPolicy", venv, buffer_size=max(args.steps, 1),
                        target_update_interval=args.dqn_target_update, seed=seed,
                        device="cpu", verbose=0)
        cb = curve_callback(args.curve_window)
        model.learn(total_timesteps=args.steps, callback=cb, progress_bar=False)
        curve, train_steps = cb.points, int(model.num_timesteps)
        model.save(run_dir / "model.zip")
        venv.close()

        def policy(obs):
            return model.predict(obs, deterministic=True)[0]

    # 2. evaluate frozen on every arena
    evals = {f"eval_{arena}": evaluate(policy, action, arena, args.eval_steps, seed)
             for arena in ARENAS}

    # 3. write the summary
    summary = {"algo": algo, "seed": seed, "train_steps": train_steps,
               "wall_time_s": time.perf_counter() - start, **evals, "curve": curve}
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


# ---------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    args = parse_args(argv)

    # 1. the runs to do (resume: skip those with a summary)
    todo, done = [], []
    for algo in args.algos:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            path = args.out / "runs" / f"{algo}_seed{seed}" / "summary.json"
            if path.exists() and not args.force:
                done.append(json.loads(path.read_text()))
            else:
                todo.append((algo, seed))
    print(f"{len(todo)} runs to do, {len(done)} already done, in {args.out}")

    # 2. run them (in --jobs worker processes)
    start = time.perf_counter()
    if args.jobs <= 1 or len(todo) <= 1:
        results = [run_one(a, s, args) for a, s in todo]
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
            futures = [pool.submit(run_one, a, s, args) for a, s in todo]
            results = []
            for (a, s), f in zip(todo, futures, strict=True):
                results.append(f.result())
                print(f"{a} seed {s}: {results[-1]['wall_time_s']:.1f} s", flush=True)
    print(f"sweep wall time {time.perf_counter() - start:.1f} s")

    # 3. the table: mean ± sd over seeds
    summaries = done + results
    print_table(summaries)
    return summaries


def print_table(summaries: list[dict[str, Any]]) -> None:
    print("| algo | seeds | " + " | ".join(f"{a} targets/1000 | {a} collisions/1000"
                                           for a in ARENAS) + " |")
    print("|---|---:|" + "---:|" * (2 * len(ARENAS)))
    for algo in ALGOS:
        rows = [s for s in summaries if s["algo"] == algo]
        if not rows:
            continue
        cells = []
        for arena in ARENAS:
            for key in ("targets_per_1000", "collisions_per_1000"):
                v = np.array([r[f"eval_{arena}"][key] for r in rows])
                sd = v.std(ddof=1) if len(v) > 1 else float("nan")
                cells.append(f"{v.mean():.1f} ± {sd:.1f}")
        print(f"| {algo} | {len(rows)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
