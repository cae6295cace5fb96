"""The world block (paper §2.1, §3, Fig. 2a, Fig. 3): a pymunk arena, the square robot, its sensors
and the targets.

One *iteration* applies one action ``u = (turn_deg, forward)``: the robot first turns in place by
``turn_deg`` (clipped to ``±max_turn``), then drives ``forward`` pixels along its new heading
(clipped to ``[-max_back, max_forward]``). Both phases run through the pymunk solver in substeps
small enough that no point of the robot moves more than ``max_substep_px`` per substep (and never
more than a quarter of the thinnest obstacle), so it cannot tunnel; obstacles block it and, with
the default ``friction = 0``, it slides along them.

Coordinates are pixels with y up; headings are degrees counter-clockwise from +x. In the robot's
own frame x points forward and y to its left.

Sensors (all at the places of Fig. 2a, order :data:`OBSTACLE_SENSORS`):

* **contact** (7 binary, US): from real pymunk contacts. A sensor fires when, during the move
  phase of the last action, the solver had to push the robot back at that place (a collision),
  or when an obstacle is within ``contact_margin`` of that place at the end of the action
  (resting contact, found with a pymunk shape query). The place of a contact is the direction of
  its contact points from the robot's centre, in eight 45-degree sectors: F (front side centre),
  FL, FR (front corners), L, R (side centres), BL, BR (back corners); a contact in the back
  sector (the centre of the back side) fires both BL and BR. A turn in place that brushes an
  obstacle is not a collision; what still touches after the action is.
* **obstacle distance** (7, CS): each sensor looks outward from its place on the body (F 0, FL
  +45, FR -45, L +90, R -90, BL +135, BR -135 degrees from the heading) through a cone of
  half-angle ``cone_half_angle`` covered by ``rays_per_cone`` rays; it reads the nearest hit in
  pixels from its place (a touching obstacle reads 0), or ``inf`` ("none") beyond
  ``obstacle_range``. Walls are obstacles; targets are not.
* **target proximity** (binary, US): an enabled target within ``proximity_range`` of the centre.
* **target distance / orientation** (CS): distance (pixels) from the centre to the nearest enabled
  target within ``target_range``, and the signed angle (degrees, in (-180, 180], positive = target
  to the robot's left) from the heading to the robot-target direction; ``inf`` if none. Target
  sensors see through obstacles (the paper's Fig. 3 regions are plain discs around the targets).

A target is **found** when the robot's centre passes within ``found_radius`` of it during an
action. The found target is disabled (invisible to the target sensors) until another target is
found, which re-enables it (§3).

Obstacle rays are cast by a compiled (numba) kernel against the static convex geometry (walls,
boxes, polygons, circles), batched over worlds, with the target sensors in the same call;
:meth:`WorldBatch.distance_numpy` (the vectorised numpy cast) and
:meth:`WorldBatch.distance_pymunk` (one pymunk ``segment_query_first`` per ray) are the
references it is tested and benchmarked against. The CS vector is eq. (1)
of the readings by :func:`neffer.sensing.cs_vector`. Motion and contacts come from pymunk. A
:class:`WorldBatch` keeps B worlds side by side in one pymunk space (far enough apart never to
interact) so one solver step moves all robots; :meth:`WorldBatch.state_dict` /
:meth:`WorldBatch.load_state_dict` checkpoint it.

Modules:

* :mod:`neffer.world.config`: :class:`WorldConfig`, the parameters and their range checks;
* :mod:`neffer.world.layout`: arena layouts (Fig. 3): parsing, validation, the shipped arenas
  (``neffer/conf/arena``), random layouts;
* :mod:`neffer.world.sensors`: :data:`SENSOR_PLACES`, :class:`Reading`, :class:`StepResult`,
  contact classification and the sensor computations;
* ``neffer.world._raycast``: the ray-casting geometry and the vectorised numpy cast;
* ``neffer.world._kernel``: the compiled sensing (ray cast and target sensors, numba);
* :mod:`neffer.world.batch`: :class:`WorldBatch` (pymunk space, stepping, targets found,
  checkpoints) and :class:`World`.
"""

from neffer.sensing import OBSTACLE_SENSORS
from neffer.world.batch import World, WorldBatch
from neffer.world.config import WorldConfig
from neffer.world.layout import (
    Layout,
    LayoutError,
    arena_names,
    load_arena,
    parse_layout,
    random_layout,
)
from neffer.world.sensors import SENSOR_PLACES, Reading, StepResult

__all__ = [
    "World",
    "WorldBatch",
    "WorldConfig",
    "Reading",
    "StepResult",
    "SENSOR_PLACES",
    "OBSTACLE_SENSORS",
    "LayoutError",
    "Layout",
    "load_arena",
    "parse_layout",
    "random_layout",
    "arena_names",
]
