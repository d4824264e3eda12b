"""Scenario tables of the static world: ``[world]`` ground keys and
``[[static]]`` primitives, strict validation naming the key, the TOML round
trip, and the ``[ground]``/``[structure]`` parameter tables."""

from __future__ import annotations

import pytest

from tubeavoid.scenario import ScenarioError, scenario_from_toml, scenario_to_toml
from tubeavoid.world.static import Box, Cylinder, GroundPlane

BASE = """name = "s"
duration_s = 10.0
[uav]
position = [0.0, 0.0, 0.0]
goal = [30.0, 0.0, 0.0]
"""

FULL = BASE + """
[world]
ground_z_m = 5.0
ground_slope_deg = 2.5
ground_slope_azimuth_deg = 45.0
[[static]]
type = "cylinder"
base = [15.0, 1.0, 5.0]
radius = 0.3
height = 12.0
[[static]]
type = "box"
center = [25.0, -6.0, 0.0]
size = [4.0, 0.5, 10.0]
yaw_deg = 30.0
[ground]
floor_margin_m = 1.5
[structure]
max_part_radius_m = 2.0
"""


def test_issue_keys_parse_into_statics_with_the_ground_first():
    s = scenario_from_toml(FULL)
    g, cyl, box = s.statics
    assert s.ground is g
    assert g == GroundPlane(5.0, slope_deg=2.5, slope_azimuth_deg=45.0)
    assert cyl == Cylinder((15.0, 1.0, 5.0), 0.3, 12.0)
    assert box == Box((25.0, -6.0, 0.0), (4.0, 0.5, 10.0), 30.0)
    assert s.params.ground.floor_margin_m == 1.5 and s.params.floor_margin_m == 1.5
    assert s.params.structure.max_part_radius_m == 2.0
    # Without the tables: no statics, no ground.
    plain = scenario_from_toml(BASE)
    assert plain.statics == () and plain.ground is None


def test_round_trip():
    s = scenario_from_toml(FULL)
    again = scenario_from_toml(scenario_to_toml(s))
    assert again.statics == s.statics and again.params == s.params
    flat = scenario_from_toml(BASE + "[world]\nground_z_m = 4.0\n")
    text = scenario_to_toml(flat)
    assert "ground_slope_deg" not in text
    assert scenario_from_toml(text).statics == (GroundPlane(4.0),)
    assert "[world]" not in scenario_to_toml(scenario_from_toml(BASE))


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        ("[world]\nground_zm = 3.0\n", "world.ground_zm: unknown key; did you mean "
                                        "'world.ground_z_m'?"),
        ("[world]\nground_z_m = 'low'\n", "world.ground_z_m: must be a number"),
        ("[world]\nground_z_m = 3.0\nground_slope_deg = 45.0\n", "world.ground_slope_deg: "
                                                                 "must be in [0, 30]"),
        ("[world]\nground_slope_deg = 3.0\n", "world.ground_slope_deg: needs world.ground_z_m"),
        ("[world]\nground_z_m = 0.2\n", "uav.position: 0.2 m from the surface of "
                                        "world.ground_z_m"),
        ("[world]\nground_z_m = 1e5\n", "world.ground_z_m: 100000 m is beyond the limit"),
        ("world = 3\n", "world: must be a table"),
        ("static = 3\n", "static: must be an array of tables"),
        ("[[static]]\ntype = 'cylindre'\n", "static[0].type: must be one of 'cylinder', 'box', "
                                             "got 'cylindre'; did you mean 'cylinder'?"),
        ("[[static]]\ntype = 'box'\ncenter = [40.0, 0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\n"
         "yawdeg = 3.0\n", "static[0].yawdeg: unknown key; did you mean 'static[0].yaw_deg'?"),
        ("[[static]]\ntype = 'box'\ncenter = [40.0, 0.0, 0.0]\n",
         "static[0].size: missing"),
        ("[[static]]\ntype = 'cylinder'\nbase = [9.0, 0.0, 5.0]\nradius = -0.3\nheight = 3.0\n",
         "static[0].radius: must be > 0"),
        ("[[static]]\ntype = 'cylinder'\nbase = [9.0, 0.0]\nradius = 0.3\nheight = 3.0\n",
         "static[0].base: must be a list of 3 numbers"),
        ("[[static]]\ntype = 'cylinder'\nbase = [9.0, 0.0, 5.0]\nradius = 0.3\nheight = 2e3\n",
         "static[0].height: 2000 m is above the limit of 1000 m"),
        ("[[static]]\ntype = 'box'\ncenter = [30.0, 0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\n",
         "uav.goal: -0.5 m from the surface of static[0]"),
        ("[structure]\nmax_part_radius_m = 0.0\n", "structure.max_part_radius_m: must be in"),
        ("[ground]\nenabled = 1\n", "ground.enabled: must be true or false"),
        ("[ground]\nfloor_margin = 1.0\n", "ground.floor_margin: unknown key; did you mean "
                                           "'ground.floor_margin_m'?"),
    ],
)
def test_bad_tables_name_the_key(extra, named):
    text = extra + BASE if extra.startswith(("world =", "static =")) else BASE + extra
    with pytest.raises(ScenarioError) as err:
        scenario_from_toml(text)
    assert named in str(err.value)


def test_ground_and_goal_clear_when_valid():
    s = scenario_from_toml(BASE + "[world]\nground_z_m = 0.41\n")
    assert s.ground.ground_z_m == 0.41
