"""Where the sensors sit: the world config's sensors, their checks, the contacts and the
afferent cells that follow them."""

from __future__ import annotations

import pytest
import torch
from conftest import compose_config

from neffer import CS_NAMES, OBSTACLE_SENSORS, Loop, Modes, RobotRNG, WorldBatch, WorldConfig
from neffer.config import build
from neffer.sensing import afferent_map
from neffer.world.sensor_layout import PAPER_SENSORS, contact_sectors


def _fired(sectors):
    return [tuple(n for n, x in zip(OBSTACLE_SENSORS, row, strict=True) if x)
            for row in sectors.tolist()]


def test_the_papers_contact_sectors():
    # counter-clockwise from the front; the back sector has no sensor and fires both corners
    assert _fired(contact_sectors(PAPER_SENSORS)) == [
        ("F",), ("FL",), ("L",), ("BL",), ("BL", "BR"), ("BR",), ("R",), ("FR",)]


def test_contacts_follow_the_places():
    # L moved to the front half of the left side is still the left sector's; BL moved to
    # the middle of the back side takes the back sector alone
    cfg = WorldConfig(sensors={"L": {"place": [0.5, 1.0]}, "BL": {"place": [-1.0, 0.0]}})
    fired = _fired(cfg.contact_table)
    assert fired[2] == ("L",) and fired[4] == ("BL",) and fired[3] == ("BL",)
    assert WorldConfig().paper_sensors and not cfg.paper_sensors


@pytest.mark.parametrize("sensors, match", [
    ({"F": {"cell": [0, 0]}}, "F and FL would set the same cell"),
    ({"F": {"cell": [3, 1]}}, r"F.cell \[3, 1\] is a cell of the target's CSs"),
    ({"F": {"cell": [0, 5]}}, r"F.cell must be \[row, column\] with ints in \[0, 4\]"),
    ({"F": {"place": [1.5, 0]}}, r"F.place must be \[x, y\] .* max\(\|x\|, \|y\|\) <= 1"),
    ({"FL": {"aim": 270}}, r"FL.aim must be a number in \[-180, 180\]"),
    ({"B": {"aim": 180}}, r"B: an extra sensor .* must give place, aim, cell, role; missing "
                          r"\['place', 'cell', 'role'\]"),
    ({"B": {"place": [-1, 0], "aim": 180, "cell": [4, 2], "role": "X"}},
     r"B.role must be one of the paper's sensors"),
    ({"T": {"place": [-1, 0], "aim": 180, "cell": [4, 2], "role": "BL"}},
     r"a sensor's name must be an identifier other than the target's CSs"),
    ({"F": {"role": "FL"}}, r"F.role of a paper sensor is its own name"),
    ({"F": {"range": 9}}, r"F: unknown keys \['range'\]"),
])
def test_bad_sensors_are_refused_naming_the_field(sensors, match):
    with pytest.raises(ValueError, match=r"WorldConfig.sensors.*" + match):
        WorldConfig(sensors=sensors)


def test_a_bad_sensor_override_names_the_config_key():
    from neffer.config import ConfigError

    with pytest.raises(ConfigError, match=r"world: WorldConfig.sensors: F and FL"):
        build(compose_config("world.sensors.F.cell=[0,0]"))


def test_the_afferent_map_follows_the_sensors_cells():
    cfg = WorldConfig(sensors={"F": {"cell": [2, 2]}})
    cs = torch.zeros(1, len(CS_NAMES))
    cs[0, CS_NAMES.index("F")] = 0.5
    x0 = afferent_map(cs, cells=cfg.afferent_cells)[0, 0]
    assert x0[2, 2] == 0.5 and x0[0, 2] == 0 and x0.sum() == 0.5
    assert afferent_map(cs)[0, 0, 0, 2] == 0.5  # the default map: Fig. 2b
    with pytest.raises(ValueError, match="cells must give the cells of the target's CSs"):
        afferent_map(cs, cells={"F": [(2, 2)]})


def test_the_loop_writes_each_cs_on_its_sensors_cell():
    parts = build(compose_config("world.sensors.F.cell=[2,2]", "world.sensors.FL.aim=0"))
    agent = parts.make_agent(1)
    rng = RobotRNG([0])
    agent.reward.reset_parameters(uniform=rng.uniform(9))
    world = WorldBatch(parts.layout, batch_size=1, config=parts.world)
    world.place_robot(600.0, 240.0, 0.0)  # facing the right wall, 40 px from it
    it = Loop(world, agent, rng).step(Modes.fill(1))
    f = float(it.reading.cs[0, CS_NAMES.index("F")])
    assert f > 0 and float(it.x0[0, 0, 2, 2]) == pytest.approx(f, rel=1e-6)
    assert float(it.x0[0, 0, 0, 2]) == 0.0


# ------------------------------------------------------------------ more than seven sensors
FRONT_PAIR = {"FML": {"place": [1.0, 0.5], "aim": 0.0, "cell": [0, 1], "role": "FL"},
              "FMR": {"place": [1.0, -0.5], "aim": 0.0, "cell": [0, 3], "role": "FR"}}


def test_extra_sensors_come_after_the_papers_seven_with_their_roles():
    cfg = WorldConfig(sensors=FRONT_PAIR, contact_sectors=16)
    assert cfg.obstacle_names == OBSTACLE_SENSORS + ("FML", "FMR")
    assert cfg.cs_names == cfg.obstacle_names + ("T", "O")
    assert cfg.rf_keys[-2:] == ("target_distance", "target_orientation")
    assert cfg.roles.tolist() == [0, 1, 2, 3, 4, 5, 6, 1, 2]
    assert WorldConfig().roles is None
    assert cfg.afferent_cells["FML"] == ((0, 1),) and list(cfg.afferent_cells)[-2:] == ["T", "O"]


def test_sensors_between_the_papers_need_finer_contact_sectors():
    with pytest.raises(ValueError, match=r"WorldConfig.contact_sectors = 8: .*\['FML', 'FMR'\]"
                                         r".*e.g. 16"):
        WorldConfig(sensors=FRONT_PAIR)
    names = OBSTACLE_SENSORS + ("FML", "FMR")
    fired = [tuple(n for n, x in zip(names, row, strict=True) if x)
             for row in WorldConfig(sensors=FRONT_PAIR, contact_sectors=16).contact_table]
    # 22.5-degree sectors: the extra sensors take the sectors beside F; on a sector halfway
    # between two sensors both fire
    assert fired[:4] == [("F",), ("FML",), ("FL",), ("FL", "L")]
    assert fired[-1] == ("FMR",)


def test_by_role_reads_the_papers_seven_for_the_reflexes():
    from neffer import Reading

    cfg = WorldConfig(sensors=FRONT_PAIR, contact_sectors=16)
    inf = float("inf")
    contact = torch.zeros(2, 9, dtype=torch.bool)
    contact[0, 7] = True  # FML touches: robot 0's FL fires
    distance = torch.full((2, 9), inf)
    distance[1, 1], distance[1, 7], distance[1, 8] = 30.0, 12.0, 5.0
    r = Reading(contact, distance, torch.zeros(2, dtype=torch.bool), torch.full((2,), inf),
                torch.full((2,), inf), torch.zeros(2, 11))
    from neffer.world.sensors import role_members

    seen = r.by_role(role_members(cfg.roles))
    assert seen.contact.shape == (2, 7) and seen.contact[0].tolist() == [
        False, True, False, False, False, False, False]
    assert seen.distance[1, 1] == 12.0 and seen.distance[1, 2] == 5.0  # the nearest of a role
    assert torch.isinf(seen.distance[0]).all()
    assert r.by_role(None) is r


def test_a_robot_with_extra_sensors_runs_learns_and_prunes_them():
    over = [f"+world.sensors.{n}={{place:[{v['place'][0]},{v['place'][1]}],aim:0,"
            f"cell:[{v['cell'][0]},{v['cell'][1]}],role:{v['role']}}}"
            for n, v in FRONT_PAIR.items()]
    parts = build(compose_config(*over, "world.contact_sectors=16", "sensing.pruned=[FMR]"))
    assert parts.world.cs_names[7:9] == ("FML", "FMR")
    agent = parts.make_agent(1)
    assert agent.reward.m.shape == (1, 11)
    rng = RobotRNG([0])
    agent.reward.reset_parameters(uniform=rng.uniform(11))
    world = WorldBatch(parts.layout, batch_size=1, config=parts.world)
    world.place_robot(600.0, 240.0, 0.0)  # facing the right wall, 40 px from it
    from neffer import pruned_mask

    loop = Loop(world, agent, rng, pruned_mask(["FMR"], cs_names=parts.world.cs_names)[None])
    it = loop.step(Modes.fill(1, learn_rf=True))
    cs = it.reading.cs[0]
    assert cs.shape == (11,) and float(cs[7]) > 0 and float(cs[8]) == 0.0  # FMR pruned
    assert float(it.x0[0, 0, 0, 1]) == pytest.approx(float(cs[7]), rel=1e-6)
    assert it.result.contact.shape == (1, 9)
    hits = torch.zeros(9, dtype=torch.int64)
    for _ in range(30):  # drive into the wall, turned 20 degrees left of it
        it = loop.step(Modes.fill(1, learn_rf=True), action=torch.tensor([[0.0, 10.0]]))
        hits += it.result.contact[0]
        if _ == 0:
            world.place_robot(600.0, 240.0, 20.0)
    assert int(hits.sum()) > 0 and int(agent.reward.n_updates[0]) > 0


def test_a_bad_extra_sensor_is_refused_naming_the_config_key():
    from neffer.config import ConfigError

    with pytest.raises(ConfigError, match=r"world: WorldConfig.contact_sectors = 8"):
        build(compose_config("+world.sensors.FML={place:[1.0,0.5],aim:0,cell:[0,1],role:FL}"))
    with pytest.raises(ConfigError, match=r"sensing.pruned: unknown CS names \['FML'\]"):
        build(compose_config("sensing.pruned=[FML]"))
