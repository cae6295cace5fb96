"""Tests of neffer.world: sensor readings against independently computed geometry and against
the plain references of the compiled sensing (``tests/_world_reference.py``), contacts, motion
safety (property test), the target mechanism, per-world reset, the independence of the worlds
of a batch, determinism, input checks and checkpoints (state_dict / load_state_dict)."""

from __future__ import annotations

import io
import math

import numpy as np
import pymunk
import pytest
import torch
from _world_reference import NumpyCast, PymunkCast, sense_numpy
from hypothesis import given, settings
from hypothesis import strategies as st

from neffer import load_arena
from neffer.config.tree import CONF_DIR
from neffer.sensing import CS_NAMES, OBSTACLE_SENSORS, cs_vector
from neffer.world import SENSOR_PLACES, LayoutError, World, WorldBatch, WorldConfig
from neffer.world.layout import Obstacle as _Ob
from neffer.world.layout import load_config_file, robot_vertices, separation

W, H = 400.0, 300.0
EMPTY = {"size": [W, H], "targets": [], "start": [200, 150, 0]}
IDX = {n: i for i, n in enumerate(OBSTACLE_SENSORS)}


def ray_angles(cfg: WorldConfig) -> np.ndarray:
    return np.linspace(-cfg.cone_half_angle, cfg.cone_half_angle, cfg.rays_per_cone)


def sensor_origin(pose, name, side=20.0, places=SENSOR_PLACES):
    x, y, hd = pose
    px, py, _ = places[name]
    c, s = math.cos(math.radians(hd)), math.sin(math.radians(hd))
    return x + (c * px - s * py) * side / 2, y + (s * px + c * py) * side / 2


def ray_to_walls(ox, oy, a_deg):
    """Distance from inside the W x H arena to its border along direction a (independent)."""
    dx, dy = math.cos(math.radians(a_deg)), math.sin(math.radians(a_deg))
    ts = []
    if dx > 1e-12:
        ts.append((W - ox) / dx)
    if dx < -1e-12:
        ts.append(-ox / dx)
    if dy > 1e-12:
        ts.append((H - oy) / dy)
    if dy < -1e-12:
        ts.append(-oy / dy)
    return min(ts)


def ray_to_circle(ox, oy, a_deg, cx, cy, r):
    dx, dy = math.cos(math.radians(a_deg)), math.sin(math.radians(a_deg))
    fx, fy = ox - cx, oy - cy
    b = fx * dx + fy * dy
    disc = b * b - (fx * fx + fy * fy - r * r)
    if disc < 0:
        return math.inf
    t = -b - math.sqrt(disc)
    return t if t >= 0 else math.inf


def expected_walls(pose, cfg):
    out = []
    places = cfg.sensor_places
    for name in OBSTACLE_SENSORS:
        ox, oy = sensor_origin(pose, name, cfg.robot_side, places)
        d = min(ray_to_walls(ox, oy, pose[2] + places[name][2] + a)
                for a in ray_angles(cfg))
        out.append(d if d <= cfg.obstacle_range else math.inf)
    return np.array(out)


@pytest.fixture
def float64():
    """Readings in float64 (their float tensors use torch's default dtype)."""
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(old)


def floats(reading):
    """The float readings (B, 9) as numpy: distances, target distance, target orientation."""
    return torch.cat([reading.distance, reading.target_distance[:, None],
                      reading.target_orientation[:, None]], dim=1).double().numpy()


def escape_policy(reading, rng):
    """Actions (B, 2) of a simple robot: on contact turn 90..270 degrees and drive 6 px, else
    drive 8 px with a small random turn (it bumps into walls and obstacles often)."""
    hit = reading.contact.any(dim=-1).numpy()
    turn = np.where(hit, rng.uniform(90, 270, len(hit)), rng.uniform(-20, 20, len(hit)))
    return np.stack([turn, np.where(hit, 6.0, 8.0)], axis=1)


def set_enabled(batch, enabled):
    """Set the target mask of every world (through a checkpoint)."""
    state = batch.state_dict()
    state["enabled"] = torch.as_tensor(enabled)
    batch.load_state_dict(state)


def set_pose_unchecked(batch, i, pose):
    """Put world i's robot at ``pose`` without the layout checks (a checkpoint may hold a pose
    slightly inside an obstacle, as the solver leaves it)."""
    state = batch.state_dict()
    state["poses"][i] = torch.tensor(pose, dtype=torch.float64)
    batch.load_state_dict(state)


# ---------------------------------------------------------------- obstacle distance sensors


@pytest.mark.parametrize("pose", [(330, 150, 0), (200, 240, 90), (70, 150, 180), (200, 45, -90),
                                  (350, 250, 30), (60, 60, -135)])
@pytest.mark.parametrize("sensors", [None, {"FL": {"aim": 0}, "FR": {"aim": 0},
                                            "L": {"place": [0.5, 1.0], "aim": 60}}])
def test_wall_distances_match_geometry(pose, sensors):
    world = World(EMPTY, **({} if sensors is None else {"sensors": sensors}))
    world.place_robot(*pose)
    got = world.sense().distance.double().numpy()
    np.testing.assert_allclose(got, expected_walls(pose, world.config), rtol=1e-5, atol=1e-4)


def test_facing_wall_at_known_distance():
    world = World(EMPTY)
    world.place_robot(W - 10 - 42.0, 150, 0)  # front face 42 px from the right wall
    assert world.sense().distance[IDX["F"]].item() == pytest.approx(42.0, abs=1e-4)


@pytest.mark.parametrize("gap,seen", [(79.5, True), (80.5, False)])
def test_obstacle_just_inside_and_outside_range(gap, seen):
    lay = {**EMPTY, "obstacles": [{"box": [110 + gap, 140, 20, 20]}], "start": [100, 150, 0]}
    d = World(lay).sense().distance[IDX["F"]].item()
    assert (d == pytest.approx(gap, abs=1e-4)) if seen else d == math.inf


@pytest.mark.parametrize("bearing,seen", [(14.0, True), (18.5, False), (-14.0, True),
                                          (-18.5, False)])
def test_obstacle_just_inside_and_outside_cone(bearing, seen):
    ox, oy = 110.0, 150.0  # F sensor of a robot at (100, 150) heading 0
    cx = ox + 50 * math.cos(math.radians(bearing))
    cy = oy + 50 * math.sin(math.radians(bearing))
    lay = {**EMPTY, "obstacles": [{"circle": [cx, cy, 2.0]}], "start": [100, 150, 0]}
    world = World(lay)
    d = world.sense().distance[IDX["F"]].item()
    want = min(ray_to_circle(ox, oy, a, cx, cy, 2.0) for a in ray_angles(world.config))
    assert math.isfinite(want) == seen
    assert d == pytest.approx(want, abs=1e-4) if seen else d == math.inf


def test_touching_obstacle_reads_zero():
    world = World(EMPTY)
    world.place_robot(W - 10.0, 150, 0)
    assert world.sense().distance[IDX["F"]].item() == pytest.approx(0.0, abs=1e-6)


def test_sensors_match_pymunk_queries():
    world = World(load_arena("heldout_hard"))
    ref = PymunkCast([world.layout])
    rng = np.random.default_rng(0)
    n = 0
    while n < 25:
        pose = (rng.uniform(10, 630), rng.uniform(10, 470), rng.uniform(-180, 180))
        try:
            world.place_robot(*pose)
        except LayoutError:
            continue
        n += 1
        np.testing.assert_allclose(world.sense().distance.numpy(), ref.distances(world.batch)[0],
                                   rtol=1e-5, atol=1e-3)


# ---------------------------------------------------------------- the compiled sensing kernel

ARENAS = ["training", "heldout_easy", "heldout_hard"]


def _place_randomly(batch, rng, worlds=None):
    """Random valid poses (uniform over each world's arena, any heading) for ``worlds``."""
    for i in range(batch.batch_size) if worlds is None else worlds:
        w, h = batch.layouts[i].size
        while True:
            try:
                batch.place_robot(rng.uniform(10, w - 10), rng.uniform(10, h - 10),
                                  rng.uniform(-180, 180), index=i)
                break
            except LayoutError:
                continue


def _random_enabled(batch, rng):
    """Random target masks (some worlds see none); padding columns stay off."""
    valid = _valid(batch)
    enabled = (rng.random(valid.shape) < 0.6) & valid
    enabled[0] = False
    set_enabled(batch, enabled)


def _valid(batch):
    out = np.zeros(tuple(batch.enabled.shape), dtype=bool)
    for i, lay in enumerate(batch.layouts):
        out[i, : len(lay.targets)] = True
    return out


def _check_sensors(batch, pymunk=True):
    """The compiled float sensors against the numpy reference (to rounding) and the obstacle
    distances against the per-ray pymunk queries; the proximity US by the target distance."""
    reading = batch.sense()
    got = floats(reading)
    np.testing.assert_allclose(got, sense_numpy(batch), rtol=1e-9, atol=1e-9)
    assert reading.target_proximity.tolist() == (got[:, 7] <= batch.config.proximity_range
                                                 ).tolist()
    if pymunk:
        np.testing.assert_allclose(got[:, :7], PymunkCast(batch.layouts).distances(batch),
                                   rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("arena", ARENAS)
def test_compiled_sensors_match_numpy_and_pymunk(arena, float64):
    batch = WorldBatch(load_arena(arena), batch_size=16)
    rng = np.random.default_rng(sum(map(ord, arena)) + 1)
    for _ in range(4):
        _place_randomly(batch, rng)
        _random_enabled(batch, rng)
        _check_sensors(batch)


def test_compiled_sensors_of_mixed_layouts_in_one_batch(float64):
    lay = {**EMPTY, "obstacles": [{"circle": [100, 100, 15]}, {"box": [250, 60, 30, 120]}],
           "targets": [[300, 250]]}
    names = [*map(load_arena, ARENAS), EMPTY, lay, *map(load_arena, ARENAS[::-1]), lay]
    batch = WorldBatch(names)
    singles = [WorldBatch([n]) for n in names]
    rng = np.random.default_rng(3)
    for _ in range(4):
        _place_randomly(batch, rng)
        _random_enabled(batch, rng)
        _check_sensors(batch)
        got = floats(batch.sense())
        state = batch.state_dict()
        for i, single in enumerate(singles):  # each world reads exactly as it would alone
            n_t = single.enabled.shape[1]
            single.load_state_dict({"poses": state["poses"][i:i + 1],
                                    "enabled": state["enabled"][i:i + 1, :n_t],
                                    "contact": state["contact"][i:i + 1]})
            assert np.array_equal(floats(single.sense())[0], got[i])


@pytest.mark.parametrize("rays,half", [(1, 0.0), (2, 10.0), (9, 30.0)])
def test_compiled_sensors_other_ray_fans(rays, half, float64):
    batch = WorldBatch(load_arena("heldout_hard"), batch_size=6, rays_per_cone=rays,
                       cone_half_angle=half)
    rng = np.random.default_rng(rays)
    for _ in range(3):
        _place_randomly(batch, rng)
        _check_sensors(batch)


def test_numpy_reference_casts_rays_from_anywhere():
    # the reference itself, from anywhere (inside obstacles and walls too): rays starting
    # outside every shape read what pymunk's segment queries read
    lay = load_arena("heldout_hard")
    cast, space = NumpyCast([lay]), PymunkCast([lay])._spaces[id(lay)]
    rng = np.random.default_rng(7)
    o = rng.uniform(-60, lay.size[0] + 60, 300) + 1j * rng.uniform(-60, lay.size[1] + 60, 300)
    d = np.exp(1j * rng.uniform(-np.pi, np.pi, 300))
    got = cast.cast(o[None], d[None])[0]
    assert np.isfinite(got).mean() > 0.9
    for k in range(300):
        if space.point_query_nearest((o[k].real, o[k].imag), 0.0,
                                     pymunk.ShapeFilter()) is not None:
            continue  # starts inside or on a shape
        end = o[k] + 2000 * d[k]
        hit = space.segment_query_first((o[k].real, o[k].imag), (end.real, end.imag), 0.0,
                                        pymunk.ShapeFilter())
        assert got[k] == pytest.approx(hit.alpha * 2000 if hit else math.inf, abs=1e-6)


@pytest.mark.parametrize("gap", [-1.0, -0.4, -0.1, 0.0, 0.4, 1.0, 2.5])
def test_obstacle_within_the_ray_backoff(gap, float64):
    # rays start RAY_BACKOFF (1 px) inside the body: an obstacle closer than that, or
    # overlapping the front by up to 1 px (the solver leaves ~0.1 px), reads 0 at F
    world = World(EMPTY)
    set_pose_unchecked(world.batch, 0, (W - 10.0 - gap, 150.0, 0.0))
    got = floats(world.batch.sense())[0]
    assert got[IDX["F"]] == pytest.approx(max(gap, 0.0), abs=1e-9)
    np.testing.assert_allclose(got, sense_numpy(world.batch)[0], rtol=1e-9, atol=1e-9)
    if gap > -0.5:  # deeper, the corner sensors' rays start inside the wall: they read its
        # far side (the ray cast sees the edge it leaves through), pymunk reads 0
        np.testing.assert_allclose(got[:7], PymunkCast([world.layout]).distances(world.batch)[0],
                                   atol=1e-3)


@pytest.mark.parametrize("y", [150.0, 160.0, 170.0])
def test_ray_along_an_edge_hits_the_corner(y, float64):
    # heading 0 and integer coordinates: the F sensor's middle ray runs exactly along the
    # box's bottom (y = 150) or top (y = 170) edge, parallel to it (a miss), and meets the
    # left edge at its end (u = 0 or 1, a hit)
    lay = {**EMPTY, "obstacles": [{"box": [200, 150, 20, 20]}], "start": [150, y, 0]}
    world = World(lay)
    got = floats(world.batch.sense())[0]
    assert got[IDX["F"]] == 40.0
    np.testing.assert_allclose(got, sense_numpy(world.batch)[0], rtol=1e-9, atol=1e-9)


def test_compiled_target_orientation_corners(float64):
    lay = {**EMPTY, "targets": [[100, 150], [200, 150], [300, 150]], "start": [200, 150, 0]}
    batch = WorldBatch(lay)
    set_enabled(batch, [[True, False, False]])  # straight behind: +180, not -180
    assert floats(batch.sense())[0, 7:].tolist() == [100.0, 180.0]
    set_enabled(batch, [[True, True, True]])  # at the centre: distance 0, orientation 0
    assert floats(batch.sense())[0, 7:].tolist() == [0.0, 0.0]
    set_enabled(batch, [[False, False, False]])
    assert floats(batch.sense())[0, 7:].tolist() == [math.inf, math.inf]


# ---------------------------------------------------------------- target sensors


@pytest.mark.parametrize("target,orientation", [((300, 150), 0.0), ((200, 250), 90.0),
                                                ((100, 150), 180.0), ((200, 50), -90.0)])
def test_target_orientation(target, orientation):
    world = World({**EMPTY, "targets": [target], "start": [200, 150, 0]})
    r = world.sense()
    assert r.target_distance.item() == pytest.approx(100.0, abs=1e-4)
    if abs(orientation) == 180.0:
        assert abs(r.target_orientation.item()) == pytest.approx(180.0, abs=1e-4)
    else:
        assert r.target_orientation.item() == pytest.approx(orientation, abs=1e-4)
    assert not r.target_proximity


def test_target_range_proximity_and_scaling():
    cfg = WorldConfig()
    lay = {**EMPTY, "targets": [[50 + cfg.target_range + 1, 150]], "start": [50, 150, 0]}
    r = World(lay).sense()
    assert r.target_distance.item() == math.inf and r.target_orientation.item() == math.inf
    assert r.cs[-2:].tolist() == [0.0, 0.0]
    r = World({**EMPTY, "targets": [[230, 150]], "start": [200, 150, 0]}).sense()
    assert r.target_proximity and r.target_distance.item() == pytest.approx(30.0)
    # eq. (1) has one implementation: the world's CS vector is cs_vector of its readings
    want = cs_vector(r.distance, r.target_distance, r.target_orientation, cfg.scaling)
    assert torch.equal(r.cs, want)
    assert r.cs.shape == (len(CS_NAMES),)


def test_target_disabled_until_another_is_found():
    lay = {**EMPTY, "targets": [[230, 150], [330, 150]], "start": [200, 150, 0]}
    world = World(lay)
    found = []
    for _ in range(6):
        res = world.step((0.0, 10.0))
        found.append(int(res.found_target))
    assert found[:2] == [-1, 0]  # the centre gets within 12 px of x = 230 on the second step
    assert world.enabled.tolist() == [False, True]
    r = world.sense()
    assert r.target_distance.item() == pytest.approx(330 - world.pose[0], abs=1e-6)
    for _ in range(8):
        res = world.step((0.0, 10.0))
        if res.found:
            break
    assert int(res.found_target) == 1
    assert world.enabled.tolist() == [True, False]  # the first one is back


def test_found_target_is_not_found_again():
    world = World({**EMPTY, "targets": [[230, 150]], "start": [200, 150, 0]})
    hits = [bool(world.step((0.0, 10.0)).found) for _ in range(3)]
    hits += [bool(world.step((180.0 if i == 0 else 0.0, 10.0)).found) for i in range(4)]
    assert sum(hits) == 1


# ---------------------------------------------------------------- contact sensors


@pytest.mark.parametrize("pose,fired", [
    ((W - 10.5, 150, 0), {"F"}),
    ((200, H - 10.5, 0), {"L"}),
    ((200, 10.5, 0), {"R"}),
    ((10.5, 150, 0), {"BL", "BR"}),  # the back side centre is seen by both back corners
    ((W - 10 * math.sqrt(2) - 0.5, 150, -45), {"FL"}),
    ((W - 10 * math.sqrt(2) - 0.5, 150, 45), {"FR"}),
    ((10 * math.sqrt(2) + 0.5, 150, -45), {"BR"}),
    ((10 * math.sqrt(2) + 0.5, 150, 45), {"BL"}),
    ((200, 150, 0), set()),
])
def test_contact_sensor_on_touching_side_only(pose, fired):
    world = World(EMPTY)
    world.place_robot(*pose)
    contact = world.sense().contact
    assert {n for n in OBSTACLE_SENSORS if contact[IDX[n]]} == fired


def test_driving_into_wall_fires_front_and_stops():
    world = World(EMPTY)
    world.place_robot(W - 18, 150, 0)  # front face 8 px from the wall
    res = world.step((0.0, 10.0))
    assert res.collided and res.contact.tolist() == [n == "F" for n in OBSTACLE_SENSORS]
    assert world.pose[0] == pytest.approx(W - 10, abs=0.2)
    res = world.step((0.0, 10.0))
    assert world.pose[0] == pytest.approx(W - 10, abs=0.2)
    world.step((180.0, 6.0))
    assert not world.sense().contact.any()


def test_slides_along_wall():
    world = World(EMPTY)
    reach = 10 * (math.cos(math.radians(60)) + math.sin(math.radians(60)))  # centre to x-extent
    world.place_robot(W - reach - 2, 150, 60)  # heading up-right into the right wall
    x0, y0, _ = world.pose
    res = world.step((0.0, 10.0))
    x, y, h = world.pose
    assert x <= W - reach + 0.2 and y - y0 > 8 and h == pytest.approx(60.0)
    assert res.collided


def test_thin_obstacle_cannot_be_tunnelled():
    lay = {**EMPTY, "obstacles": [{"box": [250, 100, 2, 100]}], "start": [230, 150, 0]}
    world = World(lay, max_forward=10.0)
    assert world.substep_px <= 0.5
    for _ in range(10):
        world.step((0.0, 10.0))
    assert world.pose[0] <= 250 - 10 + 0.2


def test_place_robot_rejects_overlap():
    world = World({**EMPTY, "obstacles": [{"box": [100, 100, 50, 50]}]})
    with pytest.raises(LayoutError, match=r"overlaps obstacles\[0\]"):
        world.place_robot(120, 120, 0)
    with pytest.raises(LayoutError, match="outside the arena"):
        world.place_robot(5, 150, 0)


@pytest.mark.parametrize("pose,name", [((math.nan, 150, 0), "x"), ((200, math.inf, 0), "y"),
                                       ((200, 150, math.nan), "heading_deg"),
                                       (("a", 150, 0), "x"), ((200, None, 0), "y")])
def test_place_robot_rejects_non_finite_pose(pose, name):
    world = World(EMPTY)
    before = world.pose
    with pytest.raises(ValueError, match=rf"place_robot: {name} must be a finite number"):
        world.place_robot(*pose)
    assert world.pose == before
    batch = WorldBatch(EMPTY, batch_size=3)
    with pytest.raises(ValueError, match="place_robot: y must be a finite number"):
        batch.place_robot([200, 200, 200], [150, math.nan, 150], 0.0)
    with pytest.raises(ValueError, match="place_robot: heading_deg"):
        batch.place_robot(200, 150, math.inf, index=1)


# ---------------------------------------------------------------- motion safety


@settings(max_examples=15, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-200, 200), st.floats(-15, 15)), min_size=20, max_size=40),
       st.sampled_from(["heldout_hard", "training"]))
def test_robot_never_leaves_arena_or_enters_obstacles(actions, arena):
    world = World(load_arena(arena))
    lay = world.layout
    w, h = lay.size
    for u in actions:
        world.step(u)
        x, y, hd = world.pose
        corners = robot_vertices(x, y, hd, world.config.robot_side)
        assert corners.min() >= -0.5 and corners[:, 0].max() <= w + 0.5
        assert corners[:, 1].max() <= h + 0.5
        body = _Ob("polygon", tuple(map(tuple, corners)), -1)
        for ob in lay.obstacles:
            assert separation(body, ob) >= -0.5, (world.pose, ob.describe())


def test_action_is_clipped():
    world = World(EMPTY)
    res = world.step((500.0, 50.0))
    assert res.action.tolist() == [180.0, 10.0]
    res = world.step((-500.0, -50.0))
    assert res.action.tolist() == [-180.0, -10.0]
    with pytest.raises(ValueError, match="shape"):
        world.step((1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="finite"):
        world.step((math.nan, 0.0))


@pytest.mark.parametrize("u", [["a", "b"], "ab", None, (1.0, None), [[1.0], [2.0, 3.0]],
                               (True, False), {"turn": 1.0}])
def test_non_numeric_action_rejected(u):
    msg = r"u must be numeric \(turn_deg, forward_px\) of shape "
    world = World(EMPTY)
    with pytest.raises(ValueError, match=msg + r"\(2,\)"):
        world.step(u)
    batch = WorldBatch(EMPTY, batch_size=2)
    with pytest.raises(ValueError, match=msg + r"\(2, 2\)"):
        batch.step([u, u])
    assert world.pose == (200.0, 150.0, 0.0)


# ---------------------------------------------------------------- batch, independence, reset


def run(world, actions):
    return [world.step(u).pose for u in actions]


def test_deterministic():
    actions = np.random.default_rng(1).uniform([-90, -10], [90, 10], size=(60, 2))
    a = torch.stack(run(World(load_arena("heldout_hard")), actions))
    b = torch.stack(run(World(load_arena("heldout_hard")), actions))
    assert torch.equal(a, b)


READING_FIELDS = ("contact", "distance", "target_proximity", "target_distance",
                  "target_orientation", "cs")
RESULT_FIELDS = ("action", "contact", "collided", "found", "found_target", "pose")


def assert_same(a, b, names):
    for f in names:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and torch.equal(x, y), f


def test_batch_matches_single_worlds():
    names = [load_arena(n) for n in ("training", "heldout_easy", "heldout_hard")]
    rng = np.random.default_rng(2)
    actions = rng.uniform([-90, -10], [90, 10], size=(40, 3, 2))
    batch = WorldBatch(names)
    singles = [World(n) for n in names]
    for u in actions:
        rb = batch.sense()
        for i, w in enumerate(singles):
            assert_same(rb[i], w.sense(), READING_FIELDS)
        res = batch.step(u)
        for i, w in enumerate(singles):
            assert_same(res[i], w.step(u[i]), RESULT_FIELDS)


@pytest.mark.parametrize("arena", ["training", "heldout_hard"])
def test_world_runs_alike_alone_and_beside_others(arena):
    # a world stepped alone and the same world at index 3 of a batch of 5 whose other worlds
    # take other (random) actions: the same bits, collisions included
    n_steps, me = 300, 3
    alone = WorldBatch(load_arena(arena), batch_size=1)
    batch = WorldBatch([load_arena(a) for a in ("heldout_easy", arena, "training", arena,
                                                 "heldout_hard")])
    rng_alone, rng_batch = np.random.default_rng(11), np.random.default_rng(11)
    others = np.random.default_rng(5)
    collisions = 0
    for _ in range(n_steps):
        ra, rb = alone.sense(), batch.sense()
        assert_same(ra[0], rb[me], READING_FIELDS)
        u = others.uniform([-180, -10], [180, 10], size=(5, 2))
        u[me] = escape_policy(rb[me:me + 1], rng_batch)[0]
        sa = alone.step(escape_policy(ra, rng_alone))
        sb = batch.step(u)
        assert_same(sa[0], sb[me], RESULT_FIELDS)
        collisions += int(sa.collided)
    assert collisions >= 10
    assert torch.equal(alone.state_dict()["poses"][0], batch.state_dict()["poses"][me])


def test_cs_vector_alike_alone_and_in_a_batch():
    # the CS vector (eq. (1) of the readings, neffer.sensing.cs_vector) of a world in a batch
    # is the one it reads alone
    batch = WorldBatch(load_arena("training"), batch_size=5)
    rng = np.random.default_rng(4)
    _place_randomly(batch, rng)
    single = WorldBatch(load_arena("training"))
    state = batch.state_dict()
    for i in range(5):
        single.load_state_dict({k: v[i:i + 1] for k, v in state.items()})
        assert torch.equal(single.sense().cs[0], batch.sense().cs[i])


def test_moves_that_meet_nothing_are_the_solvers():
    # a move far from every obstacle is done without the solver, in its arithmetic: forcing
    # every move through pymunk changes no bit
    rng = np.random.default_rng(8)
    actions = rng.uniform([-180, -10], [180, 10], size=(150, 4, 2))
    easy = load_arena("heldout_easy")
    fast, solver = WorldBatch(easy, batch_size=4), WorldBatch(easy, batch_size=4)
    solver._physics.free_reach = math.inf
    for u in actions:
        assert_same(fast.step(u), solver.step(u), RESULT_FIELDS)
    assert solver._physics.solver_moves == actions.shape[0] * actions.shape[1]
    assert fast._physics.solver_moves < 0.5 * solver._physics.solver_moves  # most met nothing


def test_reset_one_world():
    lay = {**EMPTY, "targets": [[230, 150], [330, 150]], "start": [200, 150, 0]}
    batch = WorldBatch([lay, lay, load_arena("training")])
    for _ in range(3):
        batch.step([[0.0, 10.0], [90.0, 10.0], [30.0, 10.0]])
    assert not batch.enabled[0, 0]  # world 0 found target 0
    before = batch.state_dict()
    batch.reset(index=0)
    after = batch.state_dict()
    assert after["poses"][0].tolist() == [200.0, 150.0, 0.0]
    assert after["enabled"][0].tolist() == [True, True, False, False]  # 2 of T = 4 are real
    for k in after:  # the other worlds are not touched
        assert torch.equal(after[k][1:], before[k][1:])
    batch.reset()
    assert batch.poses[2].tolist() == list(load_arena("training").start)
    for bad, err in [(3, IndexError), (-1, IndexError), (1.0, TypeError), ("0", TypeError),
                     (True, TypeError)]:
        with pytest.raises(err, match="index"):
            batch.reset(index=bad)
    with pytest.raises(IndexError, match="out of range for a batch of 3"):
        batch.place_robot(100, 100, 0, index=5)


def test_batch_shapes_and_many_worlds():
    b = WorldBatch(load_arena("training"), batch_size=12)
    r = b.sense()
    assert r.contact.shape == (12, 7) and r.contact.dtype == torch.bool
    assert r.distance.shape == (12, 7) and r.cs.shape == (12, 9)
    assert torch.equal(r.cs, cs_vector(r.distance, r.target_distance, r.target_orientation,
                                       b.config.scaling))
    assert r.target_proximity.shape == r.target_distance.shape == (12,)
    res = b.step(torch.tensor([[10.0, 8.0]]).expand(12, 2))
    assert res.pose.shape == (12, 3) and res.found.shape == (12,)
    assert torch.equal(res.pose, res.pose[0].expand(12, 3))
    single = World(load_arena("training"))
    assert torch.equal(res.pose[0], single.step((10.0, 8.0)).pose)
    assert b.substep_px.tolist() == [2.0] * 12


# ---------------------------------------------------------------- checkpoints


def _escape_steps(world, rng, n, log=None):
    for _ in range(n):
        reading = world.sense()
        res = world.step(escape_policy(reading, rng))
        if log is not None:
            log.append((reading, res))


@pytest.mark.parametrize("names", [["heldout_hard"], ["training", "heldout_easy", "heldout_hard"]
                                   * 3], ids=["B1", "B9"])
def test_checkpoint_resume_bit_identical(names):
    # a run uninterrupted against the same run saved where a robot touches an obstacle (past
    # 80 steps; the saved state through torch.save) and resumed in a fresh batch: the same
    # bits, the first action after the split starting from a contact
    names = [load_arena(n) for n in names]
    uninterrupted, first = WorldBatch(names), WorldBatch(names)
    rng_u, rng_f = np.random.default_rng(0), np.random.default_rng(0)
    log_u, log_f = [], []
    while len(log_f) < 80 or not log_f[-1][1].collided.any():
        _escape_steps(uninterrupted, rng_u, 1, log_u)
        _escape_steps(first, rng_f, 1, log_f)
    split = len(log_f)
    state = first.state_dict()
    assert state.keys() == {"poses", "enabled", "contact"} and state["contact"].any()
    assert state["poses"].dtype == torch.float64 and state["poses"].shape == (len(names), 3)
    assert state["enabled"].dtype == state["contact"].dtype == torch.bool
    buf = io.BytesIO()
    torch.save({"world": state, "rng": rng_f.bit_generator.state}, buf)
    buf.seek(0)
    saved = torch.load(buf)
    resumed = WorldBatch(names)
    resumed.load_state_dict(saved["world"])
    rng_r = np.random.default_rng()
    rng_r.bit_generator.state = saved["rng"]
    for s in (first.state_dict(), resumed.state_dict()):
        assert all(torch.equal(s[k], state[k]) and s[k].dtype == state[k].dtype for k in s)
    log_r = list(log_f)
    _escape_steps(uninterrupted, rng_u, 100, log_u)
    _escape_steps(resumed, rng_r, 100, log_r)
    after_split = 0
    for t, ((ra, sa), (rb, sb)) in enumerate(zip(log_u, log_r, strict=True)):
        assert_same(ra, rb, READING_FIELDS)
        assert_same(sa, sb, RESULT_FIELDS)
        after_split += int(sa.collided.sum()) if t >= split else 0
    assert after_split >= 3  # and it collides again after it
    assert torch.equal(uninterrupted.enabled, resumed.enabled)


def test_taking_a_checkpoint_changes_nothing():
    rng = np.random.default_rng(3)
    actions = rng.uniform([-180, -10], [180, 10], size=(120, 3, 2))
    hard = load_arena("heldout_hard")
    plain, saving = WorldBatch(hard, batch_size=3), WorldBatch(hard, batch_size=3)
    for t, u in enumerate(actions):
        if t % 7 == 0:
            saving.state_dict()
        if t % 11 == 0:  # a checkpoint loaded back into the batch that took it
            saving.load_state_dict(saving.state_dict())
        assert_same(plain.step(u), saving.step(u), RESULT_FIELDS)


def test_world_checkpoint_and_restored_contacts():
    world = World(load_arena("heldout_hard"))
    _escape_steps(world.batch, np.random.default_rng(1), 60)
    state = world.state_dict()
    assert state["poses"].shape == (1, 3)
    assert state["poses"][0].tolist() == list(world.pose)
    other = World(load_arena("heldout_hard"))
    other.load_state_dict(state)
    rng = np.random.default_rng(2)
    for _ in range(100):
        u = escape_policy(world.batch.sense(), rng)[0]
        assert torch.equal(world.sense().contact, other.sense().contact)
        assert torch.equal(world.step(u).pose, other.step(u).pose)
    # contacts are restored as saved, not recomputed from the pose
    free = World(EMPTY)
    state = free.state_dict()
    state["contact"] = torch.tensor([[True, False, True, False, False, False, True]])
    free.load_state_dict(state)
    assert free.sense().contact.tolist() == state["contact"][0].tolist()
    assert not free.step((0.0, 1.0)).collided  # the next action senses afresh


def test_load_state_dict_validates():
    batch = WorldBatch({**EMPTY, "targets": [[50, 50]]}, batch_size=2)
    good = batch.state_dict()
    assert good["enabled"].shape == (2, 1)

    def bad(**changes):
        return {**good, **changes}

    cases = [
        ({k: v for k, v in good.items() if k != "contact"}, r"missing \['contact'\]"),
        (bad(extra=1), r"unknown \['extra'\]"),
        (bad(poses=good["poses"][:1]), r"state\['poses'\] must have shape \(2, 3\)"),
        (bad(enabled=torch.ones(2, 2, dtype=torch.bool)), r"'enabled'\] must have shape \(2, 1"),
        (bad(contact=good["contact"].int()), r"'contact'\] must be bool"),
        (bad(poses=good["poses"].long()), r"'poses'\] must be floating point"),
        (bad(poses=torch.full((2, 3), math.nan, dtype=torch.float64)), "must be finite"),
        (bad(poses=good["poses"] + torch.tensor([0.0, 0.0, 180.0], dtype=torch.float64)),
         r"headings must lie in \[-180, 180\)"),
        ([1, 2], "must be a mapping"),
    ]
    for state, msg in cases:
        with pytest.raises(ValueError, match=msg):
            batch.load_state_dict(state)
    # a world with fewer targets than the batch's widest layout has padding columns
    mixed = WorldBatch([EMPTY, {**EMPTY, "targets": [[50, 50], [300, 50]]}])
    state = mixed.state_dict()
    assert state["enabled"].tolist() == [[False, False], [True, True]]
    state["enabled"] = torch.ones(2, 2, dtype=torch.bool)
    with pytest.raises(ValueError, match="padding column"):
        mixed.load_state_dict(state)
    batch.load_state_dict(good)  # unchanged by the refused loads
    assert torch.equal(batch.poses, good["poses"])


# ---------------------------------------------------------------- configuration


@pytest.mark.parametrize("field,value", [("robot_side", -1.0), ("max_turn", 200.0),
                                         ("rays_per_cone", 0), ("cone_half_angle", 60.0),
                                         ("proximity_range", 500.0), ("found_radius", 50.0),
                                         ("obstacle_range", math.inf), ("max_substep_px", 0.0)])
def test_bad_config_names_field(field, value):
    with pytest.raises(ValueError, match=rf"WorldConfig\.{field} must be"):
        WorldConfig(**{field: value})


def test_unknown_config_key():
    with pytest.raises(ValueError, match="unknown WorldConfig fields"):
        World(EMPTY, robot_size=3)


def test_hydra_config_group_matches_defaults():
    cfg = load_config_file(CONF_DIR / "world" / "default.yaml")
    world = World(load_arena("training"), **cfg)
    assert world.config == WorldConfig()



def test_pictures(tmp_path):
    from PIL import Image

    from neffer.viz.render import arena_png, run_gif

    world = World(load_arena("training"))
    poses, dists = [world.pose], [world.sense().distance.numpy()]
    for _ in range(3):
        world.step((20.0, 10.0))
        poses.append(world.pose)
        dists.append(world.sense().distance.numpy())
    png = arena_png(tmp_path / "a.png", world.layout, world.config, trajectory=np.array(poses))
    gif = run_gif(tmp_path / "r.gif", world.layout, np.array(poses), np.array(dists),
                  config=world.config, dpi=40)
    assert Image.open(png).format == "PNG"
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 4


def test_contact_prefilter_misses_no_contact(monkeypatch):
    # robots placed within the contact margin of walls and obstacles (and a little farther):
    # the resting-contact queries, prefiltered by the distance to the nearest obstacle, find
    # every contact that querying every robot finds
    from neffer.world import _physics_kernel

    full = _physics_kernel.near_obstacles

    def everyone_near(pos, edges, circles, spans, reach, out):
        out[:] = True

    world = WorldBatch(load_arena("training"), batch_size=1)
    lay, half = world.layouts[0], world.config.robot_side / 2
    w, h = lay.size
    polys = [np.array([[0, 0], [w, 0], [w, h], [0, h]], float)[::-1]]  # walls: inside out
    polys += [o.vertices for o in lay.obstacles if o.kind != "circle"]
    rng = np.random.default_rng(0)
    placed = fired = 0
    for _ in range(800):
        poly = polys[rng.integers(len(polys))]
        k = rng.integers(len(poly))
        a, b = poly[k], poly[(k + 1) % len(poly)]
        normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))  # outward (ccw)
        heading = rng.choice([0.0, 90.0, rng.uniform(-180, 180)])
        reach = half * (1 if heading % 90 == 0 else math.sqrt(2))
        p = a + rng.uniform(0, 1) * (b - a) + normal * (reach + rng.uniform(0.0, 2.5))
        contacts = []
        for near in (full, everyone_near):
            monkeypatch.setattr(_physics_kernel, "near_obstacles", near)
            try:
                world.place_robot(float(p[0]), float(p[1]), float(heading))
            except (LayoutError, ValueError):
                break
            contacts.append(world.sense().contact)
        if len(contacts) == 2:
            placed += 1
            fired += bool(contacts[1].any())
            assert torch.equal(contacts[0], contacts[1]), (p, heading)
    assert placed > 250 and fired > 50
