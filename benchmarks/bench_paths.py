"""Benchmark of the loop's special paths, each against the plain code it replaces (the naive
baseline), in the same run: what each buys of a loop iteration.

    .venv/bin/python benchmarks/bench_paths.py [--iters 300] [--rounds 7] [--batch 1 16]
                                               [--paths 'chipmunk calls' ...]

The paths, each switched off on its own (the plain code in its place):

- ``chipmunk calls``: the physics calls pymunk's ``lib`` (the chipmunk functions) directly on
  the raw ``space._space``, ``body._body``, ``shape._shape``, ``arbiter._arbiter`` pointers
  (``neffer/world/physics.py``); off: the same motion through pymunk's public API
  (``Space.step``, ``Body.velocity``, ``Space.remove``/``add``, ``Arbiter.total_impulse``,
  ``contact_point_set``);
- ``operand cache``: the settle derives the operator, the RK3 stability bound and the
  compiled loop's layouts once per set of template values (``_operands`` in
  ``neffer/perception/settle.py``, value-keyed, behind a lock); off: derived at every settle;

Two more paths were measured with this benchmark at revision 47f4c35 and bought under 5% of an
iteration, so they are gone: a cache of the afferent map's gather index (5.1%, 4.3%, 1.4% at
1, 16, 64 robots) and a draw-ahead buffer of the robots' random streams (1.9%, 3.9%, 2.4%;
docs/performance.md).

Each case times ``Loop.step`` of the default learner's phase 2 (the RF and the motor map
learn, the target navigator acts) at B robots in lockstep, in rounds that take turns (a slow
spell of the shared machine falls on all), best round reported, and checks that the plain
variant gives the same poses bit for bit. ``docs/performance.md`` quotes the table and keeps a
path only where it buys more than 5% of an iteration.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import platform
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pymunk
import torch

import neffer.perception.settle as settle_module
from neffer.world import physics


class PublicRobotSpace(physics.RobotSpace):
    """``RobotSpace`` through pymunk's public API only."""

    def _on_post_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        imp = arbiter.total_impulse
        pts = arbiter.contact_point_set.points
        if imp.x * imp.x + imp.y * imp.y <= physics._IMPULSE_EPS or not pts:
            return
        px, py = physics._mean_point(pts)
        pos = self.body.position
        self.hits.append((px - pos.x, py - pos.y, self.body.angle))

    def rest_at(self, x: float, y: float, angle: float) -> None:
        body = self.body
        self.space.remove(self.shape)
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        pymunk.Body.update_position(body, 0.0)
        body.position = (x, y)
        body.angle = angle
        self.space.add(self.shape)

    def act(self, x: float, y: float, angle: float, turn_w: float, n_turn: int,
            new_angle: float, vx: float, vy: float, n_move: int) -> tuple[float, float]:
        self.rest_at(x, y, angle)
        body, space = self.body, self.space
        self.hits.clear()
        quiet = n_turn > 0 and not self.config.turn_contacts
        if quiet:
            self.shape.collision_type = physics._QUIET_TYPE
        for _ in range(n_turn):
            body.velocity = (0.0, 0.0)
            body.angular_velocity = turn_w
            space.step(1.0)
        if quiet:
            self.shape.collision_type = physics._ROBOT_TYPE
        body.angle = new_angle
        body.angular_velocity = 0.0
        body.velocity = (vx, vy)
        for _ in range(n_move):
            space.step(1.0)
        body.velocity = (0.0, 0.0)
        for _ in range(self.config.settle_substeps):
            space.step(1.0)
        body.velocity = (0.0, 0.0)
        pymunk.Body.update_position(body, 1.0)
        pos = body.position
        return pos.x, pos.y


def _fresh_operands(net: Any, dtype: torch.dtype) -> Any:
    with torch.inference_mode(False), torch.no_grad():
        mt, zf = net.operator(dtype), net.bias(dtype)
        mt64 = mt if dtype == torch.float64 else net.operator(torch.float64)
        return settle_module._Operands(mt, zf, settle_module._rk3_stability_bound(mt64.cpu()))


@contextlib.contextmanager
def _patched(obj: Any, name: str, value: Any) -> Iterator[None]:
    saved = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, saved)


PATHS: dict[str, Callable[[], contextlib.AbstractContextManager]] = {
    "chipmunk calls": lambda: _patched(physics, "RobotSpace", PublicRobotSpace),
    "operand cache": lambda: _patched(settle_module, "_operands", _fresh_operands),
}


def _loop(batch: int, off: str | None, iters: int) -> tuple[float, np.ndarray]:
    """ms per ``Loop.step`` of phase 2 at ``batch`` robots with path ``off`` switched off, and
    the poses at the end."""
    from neffer import Loop, Modes, RobotRNG, WorldBatch
    from neffer.config import build, compose_config
    from neffer.sensing import CS_NAMES

    with PATHS[off]() if off else contextlib.nullcontext():
        parts = build(compose_config())
        world = WorldBatch(parts.layout, batch_size=batch, config=parts.world)
        agent, rng = parts.make_agent(batch), RobotRNG(list(range(batch)))
        agent.reward.reset_parameters(uniform=rng.uniform(len(CS_NAMES)))
        mm = agent.motor_map
        mm.reset_parameters(uniform=rng.uniform(mm.w_in.shape[1] * (mm.w_in.shape[2] + 2)))
        loop = Loop(world, agent, rng)
        modes = Modes.fill(batch, learn_rf=True, policy=0, learn_mm=True, explore_mm=True)
        for _ in range(20):
            loop.step(modes)
        t0 = time.perf_counter()
        for _ in range(iters):
            loop.step(modes)
        wall = (time.perf_counter() - t0) / iters
        return wall * 1e3, world.state_dict()["poses"].numpy().copy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iters", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--paths", nargs="+", default=list(PATHS), choices=list(PATHS),
                    help="the paths to switch off, one at a time")
    args = ap.parse_args()
    torch.set_num_threads(1)
    variants = [None, *args.paths]
    best = {(b, v): math.inf for b in args.batch for v in variants}
    poses: dict[tuple[int, str | None], np.ndarray] = {}
    for _ in range(args.rounds):
        for b in args.batch:
            for v in variants:
                ms, end = _loop(b, v, args.iters)
                best[b, v] = min(best[b, v], ms)
                poses[b, v] = end
    for b in args.batch:
        for v in args.paths:
            if not np.array_equal(poses[b, v], poses[b, None]):
                raise SystemExit(f"bench_paths: without {v} the run differs at B = {b}")
    print(f"# Special paths of the loop: {platform.processor() or platform.machine()}, torch "
          f"{torch.__version__}, pymunk {pymunk.version}; Loop.step of phase 2, "
          f"{args.iters} iterations, best of {args.rounds} rounds\n")
    print("| path | " + " | ".join(f"B = {b}: ms / iteration, with / without" for b in
                                     args.batch) + " | " +
          " | ".join(f"B = {b}: buys" for b in args.batch) + " |")
    print("|---|" + "---:|" * (2 * len(args.batch)))
    for v in args.paths:
        cells = [f"{best[b, None]:.3f} / {best[b, v]:.3f}" for b in args.batch]
        buys = [f"{1 - best[b, None] / best[b, v]:+.1%}" for b in args.batch]
        print(f"| {v} | " + " | ".join(cells) + " | " + " | ".join(buys) + " |")
    print("\n'buys': the share of an iteration without the path that the path saves. The same "
          "poses bit for bit without each path.")


if __name__ == "__main__":
    main()
