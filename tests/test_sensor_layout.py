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
    fired = _fired(cfg.contact_sectors)
    assert fired[2] == ("L",) and fired[4] == ("BL",) and fired[3] == ("BL",)
    assert WorldConfig().paper_sensors and not cfg.paper_sensors


@pytest.mark.parametrize("sensors, match", [
    ({"F": {"cell": [0, 0]}}, "F and FL would set the same cell"),
    ({"F": {"cell": [3, 1]}}, r"F.cell \[3, 1\] is a cell of the target's CSs"),
    ({"F": {"cell": [0, 5]}}, r"F.cell must be \[row, column\] with ints in \[0, 4\]"),
    ({"F": {"place": [1.5, 0]}}, r"F.place must be \[x, y\] .* max\(\|x\|, \|y\|\) <= 1"),
    ({"FL": {"aim": 270}}, r"FL.aim must be a number in \[-180, 180\]"),
    ({"B": {"aim": 180}}, r"unknown sensor 'B'; the sensors are"),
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
    with pytest.raises(ValueError, match="cells must give the cells of every CS"):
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
