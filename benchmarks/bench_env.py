"""Benchmark of the Gymnasium environment (neffer.envs): environment steps per second of one
``neffer/Navigation-v0`` env, of N envs through the vector env (one ``WorldBatch``, one
batched settle per step) and of N single envs in Gymnasium's ``SyncVectorEnv`` (the naive
baseline), for the CS and the pattern observations, in the same run, on one torch thread.

    .venv/bin/python benchmarks/bench_env.py [--steps 2000] [--num-envs 16]

A step is what ``env.step`` does: reflexes or the agent's (random) action, the world step,
sensing, (pattern) the settle, the RF and the reward; truncated episodes are reset as they
come (next-step autoreset in the vector envs). Prints a markdown table (the one in
``docs/envs.md``).
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium
import numpy as np
import torch

import neffer.envs  # noqa: F401  (registers neffer/Navigation-v0)
from neffer.envs import ENV_ID


def _best(fn, repeats: int = 3) -> float:
    """Best-of-``repeats`` seconds of ``fn()`` (the best run is the least disturbed)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _single(observation: str, steps: int) -> float:
    """Env steps per second of one env (``gymnasium.make``: TimeLimit and checker wrappers)."""
    env = gymnasium.make(ENV_ID, observation=observation)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]

    def run() -> None:
        for a in actions:
            if any(env.step(a)[2:4]):
                env.reset()

    run()  # warm-up: numba kernels load from their cache on first use
    return steps / _best(run)


def _vector(observation: str, steps: int, num_envs: int, mode: str) -> float:
    """Env steps per second of ``num_envs`` envs through ``gymnasium.make_vec`` (``mode``:
    ``vector_entry_point``, the NavigationVectorEnv, or ``sync``, SyncVectorEnv)."""
    envs = gymnasium.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=mode,
                              observation=observation)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    actions = [envs.action_space.sample() for _ in range(steps)]

    def run() -> None:
        for a in actions:
            envs.step(a)

    run()
    return steps * num_envs / _best(run)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps of the single env")
    ap.add_argument("--num-envs", type=int, default=16)
    args = ap.parse_args()
    torch.set_num_threads(1)
    n = args.num_envs
    vec_steps = max(args.steps * 2 // n, 50)
    rows = []
    for observation in ("cs", "pattern"):
        one = _single(observation, args.steps)
        vec = _vector(observation, vec_steps, n, "vector_entry_point")
        sync = _vector(observation, max(vec_steps // 2, 25), n, "sync")
        rows.append((observation, one, vec, sync))

    print(f"# bench_env: {ENV_ID}, arena 'training', random actions, reflexes on, "
          f"{platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"gymnasium {gymnasium.__version__}, 1 torch thread")
    print()
    print("| observation | case | env steps / s | vs SyncVectorEnv | vs 1 env |")
    print("|---|---|---:|---:|---:|")
    for observation, one, vec, sync in rows:
        print(f"| {observation} | 1 env | {one:,.0f} | | 1.0x |")
        print(f"| {observation} | {n} envs, naive: SyncVectorEnv of {n} single envs | "
              f"{sync:,.0f} | 1.0x | {sync / one:.1f}x |")
        print(f"| {observation} | {n} envs, NavigationVectorEnv (one WorldBatch, one batched "
              f"settle) | {vec:,.0f} | {vec / sync:.1f}x | {vec / one:.1f}x |")
    if not np.isfinite([v for r in rows for v in r[1:]]).all():
        raise SystemExit("a timing was not finite")


if __name__ == "__main__":
    main()
