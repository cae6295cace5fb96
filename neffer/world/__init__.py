"""The world block (paper §2.1, §3, Fig. 2a, Fig. 3): the arenas, the square robot and its
motion, its sensors, and the targets.

One *iteration* applies one action ``u = (turn_deg, forward_px)``: the robot first turns in place by
``turn_deg`` (clipped to ``±max_turn``), then drives ``forward`` pixels along its new heading
(clipped to ``[-max_back, max_forward]``), through the pymunk solver in substeps small enough that
it cannot tunnel; obstacles block it and, with the default ``friction = 0``, it slides along
them.

Coordinates are pixels with y up; headings are degrees counter-clockwise from +x. In the robot's
own frame x points forward and y to its left.

Sensors (by default the paper's seven at the places of Fig. 2a, order :data:`OBSTACLE_SENSORS`;
``WorldConfig.sensors`` moves them, re-aims them and adds more, ``neffer.world.sensor_layout``):

* **contact** (one binary per obstacle sensor, US): from real pymunk contacts. A sensor fires
  when, during the move phase of the last action, the solver had to push the robot back at
  that place (a collision), or when an obstacle is within ``contact_margin`` of that place at
  the end of the action (resting contact, found with a pymunk shape query). The place of a
  contact is the direction of its contact points from the robot's centre, in
  ``contact_sectors`` equal sectors, each firing the sensor nearest in direction; for the
  paper's eight 45-degree sectors: F (front side centre), FL, FR (front corners), L, R (side
  centres), BL, BR (back corners); a contact in the back sector (the centre of the back side)
  fires both BL and BR. A turn in place that brushes an obstacle is not a collision; what
  still touches after the action is.
* **obstacle distance** (one per obstacle sensor, CS): each sensor looks outward from its place
  on the body (F 0, FL +45, FR -45, L +90, R -90, BL +135, BR -135 degrees from the heading)
  through a cone of half-angle ``cone_half_angle`` covered by ``rays_per_cone`` rays; it reads
  the nearest hit in pixels from its place (a touching obstacle reads 0), or ``inf`` ("none")
  beyond ``obstacle_range``. Walls are obstacles; targets are not.
* **target proximity** (binary, US): an enabled target within ``proximity_range`` of the centre.
* **target distance / orientation** (CS): distance (pixels) from the centre to the nearest enabled
  target within ``target_range``, and the signed angle (degrees, in (-180, 180], positive = target
  to the robot's left) from the heading to the robot-target direction; ``inf`` if none. Target
  sensors see through obstacles (the paper's Fig. 3 regions are plain discs around the targets).

A target is **found** when the robot's centre passes within ``found_radius`` of it during an
action. The found target is disabled (invisible to the target sensors) until another target is
found, which re-enables it (§3).

A :class:`WorldBatch` holds B worlds, each with its own pymunk space, so that a world's run
depends on its own layout, config and actions alone; :meth:`WorldBatch.state_dict` /
:meth:`WorldBatch.load_state_dict` checkpoint it exactly. :class:`World` is a batch of one
without the batch dimension.

Modules:

* :mod:`neffer.world.config`: :class:`WorldConfig`, the parameters and their range checks;
* :mod:`neffer.world.layout`: arena layouts (Fig. 3): parsing, validation, the shipped arenas
  (``conf/arena``), random layouts;
* :mod:`neffer.world.geometry`: the static geometry of B arenas as the kernels read it;
* :mod:`neffer.world.sensor_layout`: where the obstacle sensors sit, aim and write on the
  RD-CNN (``WorldConfig.sensors``, Fig. 2a-b), their checks and the contact sectors;
* :mod:`neffer.world.sensors`: :data:`SENSOR_PLACES`, :class:`Reading`, :class:`StepResult` and
  the batched sensing (Fig. 2a), with its compiled ray cast ``neffer.world._sensors_kernel``;
* :mod:`neffer.world.physics`: motion and contact sensors, one pymunk space per world, with its
  compiled motion arithmetic ``neffer.world._physics_kernel``;
* :mod:`neffer.world.batch`: :class:`WorldBatch` (the state, sensing, stepping, targets found,
  checkpoints);
* :mod:`neffer.world.world`: :class:`World`.
"""

from neffer.sensing import OBSTACLE_SENSORS
from neffer.world.batch import WorldBatch
from neffer.world.config import WorldConfig
from neffer.world.layout import (
    TRAINING_LAYOUT_SEEDS,
    Layout,
    LayoutError,
    parse_layout,
    random_layout,
    read_layout,
)
from neffer.world.sensors import SENSOR_PLACES, Reading, StepResult
from neffer.world.world import World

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
    "read_layout",
    "parse_layout",
    "random_layout",
    "TRAINING_LAYOUT_SEEDS",
]
