"""Frozen robots on a suite of episodes, all in one lockstep batch (paper §3's evaluation, on
many layouts and start poses).

Every :class:`Entrant` (a frozen robot: the learner of a seed, its reflex-only control, its
designed robot, a trained RL model, a module of one's own) runs every episode of the suite:
robot ``i * E + e`` of the batch is entrant ``i`` on episode ``e``. An entrant's learned state
(its RF weights, its motor map, the CSs it does without) is replicated over its episodes;
nothing learns. The streams of robot ``(i, e)`` are seeded from the entrant's seed and the
episode's key alone, so the entrants of one seed meet the same noise on the same episode
(common random numbers), and an episode run alone gives the same bits as in the batch (a
world's run depends on its own layout, state and actions; the loop's learners and policies are
per-robot arithmetic).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from neffer._rng import RobotRNG
from neffer.evaluation.suite import Episode
from neffer.loop import Agent, Loop, Modes
from neffer.navigation import FRONT, NEAR_RANGE
from neffer.perception import TemplateBank
from neffer.policies import NO_POLICY
from neffer.protocol.records import CELL_PX
from neffer.world import WorldBatch, WorldConfig

__all__ = ["Entrant", "Evaluation", "run_suite", "stream_seed"]


@dataclass(frozen=True)
class Entrant:
    """A frozen robot to evaluate."""

    agent: str
    """Its kind: ``"learner"``, ``"control"``, ``"designed"``, an RL arm's or one's own name."""
    seed: int
    """The run's seed it was trained with; with the episode's key it seeds its streams."""
    row: int | None = 0
    """Its row in the trained agent's batch (its RF weights, motor map and pruned CSs); None:
    a robot that did not train with it (a reference robot: the control or the designed robot
    of a run that trained only its learner), which reads every CS and whose policy reads no
    learned state."""
    policy: str | None = None
    """The name of the policy (``Agent.policies``) that acts for it; None: the explorative move
    (the reflex-only robot)."""


@dataclass
class Evaluation:
    """What :func:`run_suite` measured: one record per entrant and episode."""

    entrants: list[Entrant]
    episodes: list[Episode]
    records: list[dict[str, Any]]
    """Per entrant x episode (entrant-major): ``agent``, ``seed``, ``layout``, ``level``,
    ``start``, ``iterations``, ``targets``, ``collisions``, ``targets_per_1000``,
    ``collisions_per_1000``, ``cells_visited``, and where the robot spent its iterations:
    ``target_sensed_per_1000`` (a target in the sensors' range, its distance CS > 0) and
    ``near_obstacle_per_1000`` (an obstacle ahead, F, FL or FR by role, nearer than
    ``neffer.navigation.NEAR_RANGE``), which tell a robot that circles near a target from
    one that parks in open space or against a wall."""
    paths: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    """(entrant, episode) -> (T, 4) float32 x, y, collision, found, for the episodes whose
    paths were kept."""


def stream_seed(seed: int, episode: Episode) -> int:
    """The random stream's seed of a robot of run seed ``seed`` on ``episode``."""
    state = np.random.SeedSequence([int(seed), episode.key]).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1]))


def _replicate(make_agent: Callable[[int], Agent], trained: Agent | None, rows: torch.Tensor
               ) -> Agent:
    """An agent for ``len(rows)`` robots whose robot ``j`` has the learned state of the
    trained agent's robot ``rows[j]`` (and, where the trained robots perceived with a bank of
    templates, its templates)."""
    agent = make_agent(len(rows))
    if trained is None:
        return agent
    if isinstance(trained.net, TemplateBank):
        agent.net = trained.net.select(rows)
    for name in ("reward", "motor_map"):
        src, dst = getattr(trained, name), getattr(agent, name)
        if src is None or dst is None:
            continue
        keys = set(type(src).PER_ROBOT)
        state = src.state_dict()
        dst.load_state_dict({k: v.index_select(0, rows).clone() if k in keys else v.clone()
                             for k, v in state.items()})
    return agent


def run_suite(make_agent: Callable[[int], Agent], entrants: Sequence[Entrant],
              episodes: Sequence[Episode], world: WorldConfig, *,
              trained: Agent | None = None, pruned: torch.Tensor | None = None,
              keep_paths: Callable[[int, Episode], bool] | None = None,
              progress_bar: bool = False, settle_all: bool = False) -> Evaluation:
    """Run every entrant on every episode, frozen, in one lockstep batch.

    ``make_agent(B)`` builds the agent for B robots (its policies by name; with the reflexes);
    ``trained``: the agent whose robots' learned state the entrants' ``row`` names (None: the
    agents hold no learned state, e.g. a trained RL model's policy); ``pruned`` (R, C) bool:
    the CSs each trained robot does without. ``keep_paths(i, episode)``: whether to keep the
    path of entrant ``i`` on that episode (default: none). The entrants whose policy reads no
    pattern (``Policy.reads_pattern``; the explorative move reads none) run as a batch of
    their own that settles nothing; ``settle_all``: every robot in one batch that settles
    all (the same records, bit for bit; the plain path the tests compare it with). Returns
    the :class:`Evaluation`."""
    entrants, episodes = list(entrants), list(episodes)
    if not entrants or not episodes:
        raise ValueError(f"run_suite: needs at least one entrant and one episode, got "
                         f"{len(entrants)} and {len(episodes)}")
    n_e = len(episodes)
    have = None
    if trained is not None:
        have = next(m.batch_size for m in (trained.reward, trained.motor_map) if m is not None)
    if pruned is not None:
        have = pruned.shape[0] if have is None else min(have, pruned.shape[0])
    bad = [en for en in entrants if en.row is not None and (
        en.row < 0 or (have is not None and en.row >= have))]
    if bad:
        raise ValueError(f"run_suite: entrant {bad[0].agent!r} (seed {bad[0].seed}) names row "
                         f"{bad[0].row}; the trained robots are rows 0..{(have or 1) - 1}")
    policies = make_agent(1).policies
    names = list(policies)
    for en in entrants:
        if en.policy is not None and en.policy not in names:
            raise ValueError(f"run_suite: entrant {en.agent!r} acts by policy {en.policy!r}, "
                             f"the agent has {names}")
    # The robots whose policy reads no pattern (the reflex-only control, the designed robot)
    # run as a batch of their own that settles nothing: the same runs, bit for bit, without
    # the settle of most of a reference-heavy batch.
    blind = [not settle_all and (en.policy is None or not policies[en.policy].reads_pattern)
             for en in entrants]
    records: list[dict[str, Any] | None] = [None] * (len(entrants) * n_e)
    paths: dict[tuple[int, int], np.ndarray] = {}
    for part in (False, True):
        index = [i for i, b_ in enumerate(blind) if b_ == part]
        if not index:
            continue
        got, kept = _run_batch(make_agent, trained, [entrants[i] for i in index], episodes,
                               world, pruned, names, blind=part,
                               keep=None if keep_paths is None else
                               (lambda j, ep, index=index: keep_paths(index[j], ep)),
                               progress_bar=progress_bar)
        for j, i in enumerate(index):
            records[i * n_e:(i + 1) * n_e] = got[j * n_e:(j + 1) * n_e]
        paths.update(((index[j], e), path) for (j, e), path in kept.items())
    return Evaluation(entrants, episodes, records, paths)


def _run_batch(make_agent: Callable[[int], Agent], trained: Agent | None,
               entrants: list[Entrant], episodes: list[Episode], world: WorldConfig,
               pruned: torch.Tensor | None, names: list[str], *, blind: bool,
               keep: Callable[[int, Episode], bool] | None, progress_bar: bool
               ) -> tuple[list[dict[str, Any]], dict[tuple[int, int], np.ndarray]]:
    """``entrants`` on every episode in one lockstep batch: their records (entrant-major)
    and kept paths. ``blind``: none of them reads a pattern, so the batch perceives with no
    RD-CNN (and holds no learners: their policies read no learned state)."""
    n_e = len(episodes)
    b = len(entrants) * n_e
    # a robot of no row takes row 0's learned state, which its policy does not read
    rows = torch.tensor([0 if en.row is None else en.row for en in entrants]
                        ).repeat_interleave(n_e)
    agent = _replicate(make_agent, trained, rows)
    if blind:
        agent = dataclasses.replace(agent, net=None, reward=None, motor_map=None, tuner=None)
    policy = torch.tensor([NO_POLICY if en.policy is None else names.index(en.policy)
                           for en in entrants]).repeat_interleave(n_e)
    world_batch = WorldBatch([ep.layout for ep in episodes] * len(entrants), config=world)
    starts = np.array([ep.start for ep in episodes] * len(entrants), dtype=np.float64)
    world_batch.place_robot(starts[:, 0], starts[:, 1], starts[:, 2])
    rng = RobotRNG([stream_seed(en.seed, ep) for en in entrants for ep in episodes])
    if pruned is not None:
        untrained = torch.tensor([en.row is None for en in entrants]).repeat_interleave(n_e)
        pruned = pruned.index_select(0, rows) & ~untrained[:, None]
    loop = Loop(world_batch, agent, rng, pruned)
    loop.restart(torch.ones(b, dtype=torch.bool))  # an episode's first DRF knows no history
    off = torch.zeros(b, dtype=torch.bool)
    modes = Modes(learn_rf=off, policy=policy, learn_mm=off, explore_mm=off)

    length = torch.tensor([ep.iterations for ep in episodes] * len(entrants))
    t_max = int(length.max())
    targets = torch.zeros(b, dtype=torch.int64)
    collisions = torch.zeros(b, dtype=torch.int64)
    sensed = torch.zeros(b, dtype=torch.int64)
    near = torch.zeros(b, dtype=torch.int64)
    front = [i for i, s in enumerate(world.sensors) if s.role in FRONT]
    t_cs = len(world.sensors)  # the target distance CS follows the obstacle sensors' CSs
    size = np.array([max(ep.layout.size[0] for ep in episodes),
                     max(ep.layout.size[1] for ep in episodes)])
    grid = np.ceil(size / CELL_PX).astype(np.int64) + 1
    visited = np.zeros((b, int(grid[0] * grid[1])), dtype=bool)
    kept = [i * n_e + e for i in range(len(entrants)) for e, ep in enumerate(episodes)
            if keep is not None and keep(i, ep)]
    track = np.zeros((t_max, len(kept), 4), dtype=np.float32)
    robot = np.arange(b)
    for t in tqdm(range(t_max), desc="evaluation" + (", reference robots" if blind else ""),
                  unit="it", disable=not progress_bar,
                  leave=False, dynamic_ncols=True):
        it = loop.step(modes)
        on = length > t
        collisions += it.collision & on
        targets += it.found & on
        sensed += (it.reading.cs[:, t_cs] > 0) & on
        near += (it.reading.distance[:, front] < NEAR_RANGE).any(dim=1) & on
        pose = it.result.pose.numpy()
        cell = np.clip(np.floor(pose[:, :2] / CELL_PX).astype(np.int64), 0, grid - 1)
        live = on.numpy()
        visited[robot[live], (cell[:, 0] * grid[1] + cell[:, 1])[live]] = True
        if kept:
            track[t, :, :2] = pose[kept, :2]
            track[t, :, 2] = it.result.collided.numpy()[kept]
            track[t, :, 3] = it.result.found.numpy()[kept]

    cells = visited.sum(axis=1)
    records = []
    for i, en in enumerate(entrants):
        for e, ep in enumerate(episodes):
            r = i * n_e + e
            n = int(length[r])
            records.append({
                "agent": en.agent, "seed": en.seed, "layout": ep.layout.name,
                "level": ep.level, "start": ep.start_index, "iterations": n,
                "targets": int(targets[r]), "collisions": int(collisions[r]),
                "targets_per_1000": 1000.0 * int(targets[r]) / n,
                "collisions_per_1000": 1000.0 * int(collisions[r]) / n,
                "cells_visited": int(cells[r]),
                "target_sensed_per_1000": 1000.0 * int(sensed[r]) / n,
                "near_obstacle_per_1000": 1000.0 * int(near[r]) / n})
    paths = {}
    for k, r in enumerate(kept):
        i, e = divmod(r, n_e)
        paths[(i, e)] = track[: episodes[e].iterations, k].copy()
    return records, paths
