"""The robot's motion and its contact sensors (paper §2.1, §3): one pymunk space per world.

One *action* ``u = (turn_deg, forward_px)`` turns the robot in place by ``turn_deg`` (clipped to
``±max_turn``), then drives ``forward`` pixels along the new heading (clipped to
``[-max_back, max_forward]``). Both phases run through the pymunk solver in substeps small
enough that no point of the robot moves more than the world's ``substep_px`` per substep (at
most ``max_substep_px`` and a quarter of the thinnest obstacle of its arena), so it cannot
tunnel; obstacles block it and, with the default ``friction = 0``, it slides along them. The
body has an infinite moment: contacts never turn it, and the heading after an action is the
commanded one.

Contacts (the contact sensors, US): a sensor fires when, during the move phase, the solver
pushed the robot back at that place (a collision; pushes of the turn phase too with
``turn_contacts``), or when an obstacle lies within ``contact_margin`` of that place at the end
of the action (resting contact, a pymunk shape query with the body grown by the margin). The
place of a contact is the direction of its contact points from the centre
(:func:`neffer.world.sensors.classify`).

Each world has a space of its own, with its arena at its own origin, and its own substep
counts, so a world's motion is a function of its own state and action alone, whatever the
other worlds of the batch do. Every action that goes through the solver starts from a state
given by the pose alone: the robot's shape is taken out of the space and put back at the pose,
at rest, which drops the solver's cached contacts, warm-start impulses and collision-pair
hints, and the overlap correction the solver leaves pending for the next step is applied at
the end of the action; so a space rebuilt from a checkpoint steps exactly as the one that
ran. A move that meets nothing (its path stays farther
from every obstacle than the contact probe reaches) is done without the solver, in the
solver's own arithmetic (``neffer.world._physics_kernel``): the same bits, for a fraction of
the cost.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib as _cp

from neffer.world import _physics_kernel
from neffer.world.config import WorldConfig
from neffer.world.geometry import Geometry, wall_boxes
from neffer.world.layout import Layout
from neffer.world.sensors import classify

__all__ = ["Physics", "RobotSpace", "substep_px"]

# the robot's collision type while its pushes are contacts (a handler records them), and while
# they are not (the turn phase, without turn_contacts: no handler, no callback)
_ROBOT_TYPE, _OBSTACLE_TYPE, _QUIET_TYPE = 1, 2, 3
_CAT_OBSTACLE, _CAT_ROBOT, _CAT_PROBE = 0b001, 0b010, 0b100
_IMPULSE_EPS = 1e-9


def substep_px(layout: Layout, config: WorldConfig) -> float:
    """The largest move of any point of the robot within one physics substep in ``layout``:
    ``max_substep_px``, or a quarter of the thinnest thing the robot could hit (an obstacle,
    or the robot itself) if that is less, so that it cannot tunnel."""
    thinnest = min([config.robot_side] + [o.thickness for o in layout.obstacles])
    return min(config.max_substep_px, thinnest / 4.0)


def _mean_point(points: Sequence[Any]) -> tuple[float, float]:
    """The mean of the contact points of a pymunk contact point set (both shapes' points)."""
    n = 2 * len(points)
    return (sum(p.point_a.x + p.point_b.x for p in points) / n,
            sum(p.point_a.y + p.point_b.y for p in points) / n)


class RobotSpace:
    """One world's pymunk space: the static shapes of ``layout`` (border walls, boxes, polygons,
    circles) in the layout's own coordinates, the square robot (mass 1, infinite moment) and
    its contact probe (the body grown by ``contact_margin``, queried, never simulated).

    The substeps call chipmunk (pymunk's ``lib``) directly: an action is a few dozen calls of
    microseconds each, where pymunk's wrappers would cost more than the physics.
    """

    def __init__(self, layout: Layout, config: WorldConfig) -> None:
        self.config = config
        self.sectors = config.contact_table
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        obstacle_filter = pymunk.ShapeFilter(categories=_CAT_OBSTACLE)
        shapes: list[pymunk.Shape] = [pymunk.Poly(space.static_body, box)
                                      for box in wall_boxes(*layout.size)]
        for o in layout.obstacles:
            if o.kind == "circle":
                x, y, r = o.circle
                shapes.append(pymunk.Circle(space.static_body, r, (x, y)))
            else:
                shapes.append(pymunk.Poly(space.static_body, [tuple(v) for v in o.vertices]))
        for s in shapes:
            s.collision_type = _OBSTACLE_TYPE
            s.filter = obstacle_filter
            s.friction = config.friction
            s.elasticity = 0.0
        space.add(*shapes)
        side = config.robot_side
        self.body = pymunk.Body(1.0, math.inf)
        self.shape = pymunk.Poly.create_box(self.body, (side, side))
        self.shape.collision_type = _ROBOT_TYPE
        self.shape.filter = pymunk.ShapeFilter(categories=_CAT_ROBOT, mask=_CAT_OBSTACLE)
        self.shape.friction = config.friction
        self.shape.elasticity = 0.0
        self.probe = pymunk.Poly.create_box(self.body, (side + 2 * config.contact_margin,) * 2)
        self.probe.filter = pymunk.ShapeFilter(categories=_CAT_PROBE, mask=_CAT_OBSTACLE)
        space.add(self.body, self.shape)
        space.on_collision(_ROBOT_TYPE, _OBSTACLE_TYPE, post_solve=self._on_post_solve)
        self.space = space
        self._space, self._body, self._shape = space._space, self.body._body, self.shape._shape
        self.hits: list[tuple[float, float, float]] = []

    def _on_post_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        # a push of the solver (a collision): its place on the body (the mean of the contact
        # points of both shapes), with the heading at the push (a turn's contacts are placed on
        # the body as it was then)
        arb = arbiter._arbiter
        imp = _cp.cpArbiterTotalImpulse(arb)
        n = _cp.cpArbiterGetCount(arb)
        if imp.x * imp.x + imp.y * imp.y <= _IMPULSE_EPS or n == 0:
            return
        sx = sy = 0.0
        for i in range(n):
            a, b = _cp.cpArbiterGetPointA(arb, i), _cp.cpArbiterGetPointB(arb, i)
            sx += a.x + b.x
            sy += a.y + b.y
        pos = _cp.cpBodyGetPosition(self._body)
        self.hits.append((sx / (2 * n) - pos.x, sy / (2 * n) - pos.y,
                          _cp.cpBodyGetAngle(self._body)))

    def rest_at(self, x: float, y: float, angle: float) -> None:
        """Put the robot at (x, y) with heading ``angle`` (radians), at rest, with no state of
        the solver left from earlier steps: the shape leaves the space (dropping its cached
        contacts, warm-start impulses and collision pairs), the body's pending overlap
        correction (the solver's bias velocity, applied at the next step) is cleared by a
        position update of zero length, and the shape joins again at the pose."""
        body = self._body
        _cp.cpSpaceRemoveShape(self._space, self._shape)
        _cp.cpBodySetVelocity(body, (0.0, 0.0))
        _cp.cpBodySetAngularVelocity(body, 0.0)
        _cp.cpBodyUpdatePosition(body, 0.0)
        _cp.cpBodySetPosition(body, (x, y))
        _cp.cpBodySetAngle(body, angle)
        _cp.cpSpaceAddShape(self._space, self._shape)

    def act(self, x: float, y: float, angle: float, turn_w: float, n_turn: int,
            new_angle: float, vx: float, vy: float, n_move: int) -> tuple[float, float]:
        """One action through the solver from rest at (x, y, ``angle``): ``n_turn`` substeps
        turning by ``turn_w`` radians, the heading set to ``new_angle``, ``n_move`` substeps
        moving by (vx, vy) px, then ``settle_substeps`` at rest, and the last overlap
        correction. Returns the new position; the pushes recorded are in :attr:`hits` as
        (dx, dy, heading) from the centre."""
        self.rest_at(x, y, angle)
        body, space, step = self._body, self._space, _cp.cpSpaceStep
        set_v, set_w = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity
        self.hits.clear()
        quiet = n_turn > 0 and not self.config.turn_contacts
        if quiet:
            _cp.cpShapeSetCollisionType(self._shape, _QUIET_TYPE)
        for _ in range(n_turn):
            # reset each substep: a push off an obstacle during a turn must not persist
            set_v(body, (0.0, 0.0))
            set_w(body, turn_w)
            step(space, 1.0)
        if quiet:
            _cp.cpShapeSetCollisionType(self._shape, _ROBOT_TYPE)
        _cp.cpBodySetAngle(body, new_angle)
        set_w(body, 0.0)
        set_v(body, (vx, vy))  # set once: the solver only removes blocked components
        for _ in range(n_move):
            step(space, 1.0)
        set_v(body, (0.0, 0.0))
        for _ in range(self.config.settle_substeps):
            step(space, 1.0)
        # the overlap correction the last substep computed (the solver's bias velocity, which
        # it would apply at the next step), applied now at rest: the action ends with it done
        set_v(body, (0.0, 0.0))
        _cp.cpBodyUpdatePosition(body, 1.0)
        pos = _cp.cpBodyGetPosition(body)
        return pos.x, pos.y

    def resting_contacts(self, angle: float) -> np.ndarray:
        """(S,) bool: the contact sensors at which an obstacle lies within ``contact_margin``
        of the body where it stands (heading ``angle`` radians)."""
        out = np.zeros(self.sectors.shape[1], dtype=bool)
        infos = self.space.shape_query(self.probe)
        if infos:
            bx, by = self.body.position
            for info in infos:
                pts = info.contact_point_set.points
                if pts:
                    px, py = _mean_point(pts)
                    out |= classify(px - bx, py - by, angle, self.sectors)
        return out


class Physics:
    """The motion of B robots, one :class:`RobotSpace` per world, and their contact sensors.

    ``layouts`` (B,) and their ``geometry``; ``config`` the :class:`WorldConfig`. Broken
    contact sensors (``config.broken_contacts``) never fire.
    """

    def __init__(self, layouts: Sequence[Layout], geometry: Geometry,
                 config: WorldConfig) -> None:
        self.config = config
        self.geometry = geometry
        self.sectors = config.contact_table
        self.spaces = [RobotSpace(lay, config) for lay in layouts]
        self.substep_px = np.array([substep_px(lay, config) for lay in layouts])
        self.limits = np.array([config.max_turn, config.max_back, config.max_forward],
                               dtype=np.float64)
        half = config.robot_side / 2.0
        self.half_diagonal = half * math.sqrt(2.0)
        # beyond this distance of the centre (the probe's circumradius and a pixel) nothing
        # touches the body or the probe
        self.probe_reach = (half + config.contact_margin) * math.sqrt(2.0) + 1.0
        self.free_reach = self.probe_reach
        """A move whose path keeps farther than this from every obstacle meets nothing and
        is done without the solver (infinity: every move goes through the solver)."""
        self.working = np.array([n not in config.broken_contacts
                                 for n in config.obstacle_names])
        self.solver_moves = 0
        """How many world-actions went through the solver so far (the others met nothing)."""

    def place(self, worlds: np.ndarray, pos: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Put the robots of ``worlds`` (K,) at ``pos`` (K, 2) with headings ``angle`` (K,)
        radians, at rest; returns their contact sensors (K, S)."""
        for k, i in enumerate(worlds):
            self.spaces[i].rest_at(float(pos[k, 0]), float(pos[k, 1]), float(angle[k]))
        return self._resting(worlds, pos, angle)

    def _resting(self, worlds: np.ndarray, pos: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Resting contacts (K, S) of the robots of ``worlds`` at ``pos`` (K, 2), queried only
        for those with an edge or circle within the probe's reach of the centre (the others'
        queries would find nothing)."""
        g = self.geometry
        out = np.zeros((len(worlds), len(self.working)), dtype=bool)
        near = np.empty(len(worlds), dtype=bool)
        _physics_kernel.near_obstacles(pos, g.edges, g.circles, g.spans[worlds],
                                       self.probe_reach, near)
        for k in np.flatnonzero(near):
            out[k] = self.spaces[worlds[k]].resting_contacts(float(angle[k]))
        return out & self.working

    def step(self, u: np.ndarray, pos: np.ndarray, heading: np.ndarray, angle: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply the actions ``u`` (B, 2) to robots at ``pos`` (B, 2) with headings
        ``heading`` (B,) degrees (``angle`` (B,) the same in radians). Returns the clipped
        actions (B, 2), the new positions (B, 2), headings (B,) degrees and radians, and the
        contact sensors (B, S) bool."""
        n_b, g = len(u), self.geometry
        action, new_pos = np.empty((n_b, 2)), np.empty((n_b, 2))
        new_heading, new_angle, turn_w = np.empty(n_b), np.empty(n_b), np.empty(n_b)
        counts, velocity = np.empty((n_b, 2), dtype=np.int64), np.empty((n_b, 2))
        free = np.empty(n_b, dtype=bool)
        _physics_kernel.plan_actions(u, pos, heading, self.limits, self.substep_px,
                                     self.half_diagonal, g.edges, g.circles, g.spans,
                                     self.free_reach, action, new_heading, new_angle, turn_w,
                                     counts, velocity, new_pos, free)
        contact = np.zeros((n_b, len(self.working)), dtype=bool)
        slow = np.flatnonzero(~free)
        self.solver_moves += len(slow)
        if len(slow):
            for i, (x, y), a0, w, (n_turn, n_move), a1, (vx, vy) in zip(
                    slow.tolist(), pos[slow].tolist(), angle[slow].tolist(),
                    turn_w[slow].tolist(), counts[slow].tolist(), new_angle[slow].tolist(),
                    velocity[slow].tolist(), strict=True):
                space = self.spaces[i]
                new_pos[i] = space.act(x, y, a0, w, n_turn, a1, vx, vy, n_move)
                for dx, dy, at in space.hits:
                    contact[i] |= classify(dx, dy, at, self.sectors)
            contact[slow] |= self._resting(slow, new_pos[slow], new_angle[slow])
        contact &= self.working
        return action, new_pos, new_heading, new_angle, contact
