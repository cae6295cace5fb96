"""How stable a trained run's code is under sensor noise, shared by the study scripts
(``ablations.py``, ``compare.py``): the fraction of readings whose motor-map winner changes
when the CSs get 2% noise (``neffer.perception.winner_change_fraction``), with each seed's
trained map and the run's own templates, on the readings of a reflex-only robot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

STABILITY_READINGS = 1000
"""Iterations of the reflex-only robot whose readings the stability measure perturbs."""


def readings(seed: int, iterations: int = STABILITY_READINGS) -> tuple[Any, Any]:
    """The CSs (n, C) and target orientations (n,) of a reflex-only robot on the training
    arena from its start, seeded: the readings every code is perturbed on."""
    import torch

    from neffer import RobotRNG
    from neffer.config import build, compose_config
    from neffer.loop import Agent, Loop
    from neffer.world import WorldBatch

    parts = build(compose_config())
    world = WorldBatch([parts.layout], config=parts.world)
    loop = Loop(world, Agent(reflexes=parts.reflexes), RobotRNG([seed]))
    cs, orientation = [], []
    for _ in range(iterations):
        it = loop.step()
        cs.append(it.reading.cs[0].clone())
        orientation.append(it.reading.target_orientation[0].clone())
    return torch.stack(cs), torch.stack(orientation)


def winner_changes(run_dir: Path, cs: Any, orientation: Any) -> dict[int, float]:
    """Seed -> the fraction of ``cs`` whose winner changes under 2% noise, with that seed's
    trained map and the run's templates (the hand-set ones, or those it tuned or evolved:
    ``neffer.evaluation.load_run``); empty for a run whose learner acts without a map."""
    import torch

    from neffer.evaluation.trained import load_run
    from neffer.perception import TemplateBank, winner_change_fraction

    run = load_run(run_dir)
    agent = run.agent
    if agent.motor_map is None or run.parts.navigation.policy != "motor_map":
        return {}
    side = agent.navigation.side(orientation)
    fractions = {}
    for i, seed in enumerate(run.seeds):
        gen = torch.Generator().manual_seed(int(seed))
        # robot i is seed i's learner; where each seed has templates of its own, its own
        net = agent.net.net_of(i) if isinstance(agent.net, TemplateBank) else agent.net
        fractions[int(seed)] = winner_change_fraction(
            agent.encoder, agent.motor_map.w_in[i], cs, net, feature=agent.feature,
            settle=agent.settle, side=side, cells=run.parts.world.afferent_cells,
            generator=gen)
    return fractions
