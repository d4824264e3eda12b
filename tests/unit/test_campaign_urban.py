"""The campaign's ground option and ``urban`` class: the same encounters with
a ground added, an unchanged default class mix and manifest, and the urban
design rules checked on the written scenario files."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from tubeavoid.campaign.config import (
    ALL_CLASSES,
    CLASSES,
    CampaignConfig,
    GeneratorConfig,
)
from tubeavoid.campaign.generator import _horizontal_gap, generate_encounters
from tubeavoid.world.static import Box, Cylinder, GroundPlane

MARGIN_M = 2.0

# sha256 of the TOML files and classes of encounters 0..29 of seeds 0 and
# 2026 at the default configuration, recorded on main before the urban class
# and the ground option existed (tests/unit/test_campaign_generator.py's
# seeds): adding them changed no existing encounter.
DEFAULT_HASH = "9d1090f79449e13ce25011b36a0714fae813e11f0c0baaf6bfb4ec88635782f9"


def _hash(encounters) -> str:
    h = hashlib.sha256()
    for e in encounters:
        h.update(e.toml.encode())
        h.update(e.encounter_class.encode())
    return h.hexdigest()


def test_default_mix_and_manifest_unchanged():
    assert "urban" not in CLASSES and ALL_CLASSES == (*CLASSES, "urban")
    assert GeneratorConfig().classes == CLASSES
    d = GeneratorConfig().to_dict()
    assert not any(k.startswith("urban_") or k == "ground_z_m" for k in d)
    assert "ground_z_m" in GeneratorConfig(ground_z_m=(3, 8)).to_dict()
    assert "urban_poles" in GeneratorConfig(classes=("urban",)).to_dict()
    CampaignConfig(n=1, seed=0, generator=GeneratorConfig(classes=CLASSES + ("urban",)))


def test_ground_option_adds_only_the_ground():
    base = generate_encounters(12, 5)
    grounded = generate_encounters(12, 5, GeneratorConfig(ground_z_m=(3.0, 8.0)))
    depths = []
    for a, b in zip(base, grounded, strict=True):
        sa, sb = a.scenario(), b.scenario()
        assert sa.statics == () and len(sb.statics) == 1
        g = sb.ground
        assert isinstance(g, GroundPlane) and g.slope_deg == 0.0 and 3.0 <= g.ground_z_m <= 8.0
        depths.append(g.ground_z_m)
        assert a.encounter_class == b.encounter_class and a.sim_seed == b.sim_seed
        assert sa.goal.tolist() == sb.goal.tolist()
        for oa, ob in zip(sa.obstacles, sb.obstacles, strict=True):
            assert oa.radius == ob.radius
            np.testing.assert_array_equal(oa.position, ob.position)
            np.testing.assert_array_equal(oa.velocity, ob.velocity)
    assert np.std(depths) > 0.5  # drawn per encounter


@pytest.fixture(scope="module")
def urban():
    return generate_encounters(8, 11, GeneratorConfig(classes=("urban",)))


def test_urban_design_rules(urban):
    cfg = GeneratorConfig()
    for e in urban:
        scen = e.scenario()
        assert e.encounter_class == "urban"
        g, *prims = scen.statics
        assert isinstance(g, GroundPlane) and 3.0 <= g.ground_z_m <= 8.0
        n_pole = sum(isinstance(p, Cylinder) for p in prims)
        n_box = len(prims) - n_pole
        assert cfg.urban_poles[0] <= n_pole <= cfg.urban_poles[1]
        assert cfg.urban_walls[0] + cfg.urban_boxes[0] <= n_box
        assert n_box <= cfg.urban_walls[1] + cfg.urban_boxes[1]
        assert cfg.urban_spheres[0] <= len(scen.obstacles) <= cfg.urban_spheres[1]
        for p in prims:
            # standing on the ground
            assert p.z_range[1] == pytest.approx(g.ground_z_m, abs=1e-9)
            assert isinstance(p, Cylinder | Box)
            # start and goal at least 4 m away
            assert p.signed_distance(np.array([scen.uav_position, scen.goal])).min() >= 4.0
        # every two primitives at least urban_min_gap_m apart horizontally
        for i in range(len(prims)):
            for j in range(i + 1, len(prims)):
                assert _horizontal_gap(prims[i], prims[j]) >= cfg.urban_min_gap_m - 0.02
        # at least one primitive within the margin of the straight path
        x = np.linspace(0.0, scen.goal[0], 600)
        path = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
        assert min(p.signed_distance(path).min() for p in prims) < MARGIN_M
        # the spheres keep 0.5 m from every primitive and the ground over the flight
        t = np.arange(0.0, 12.0, 0.05)
        for o in scen.obstacles:
            c = o.positions(t)
            for p in scen.statics:
                assert p.signed_distance(c).min() - o.radius >= 0.5 - 1e-9


def test_horizontal_gap_exact_cases():
    a = Cylinder((0.0, 0.0, 5.0), 0.5, 4.0)
    b = Cylinder((6.0, 0.0, 5.0), 0.5, 10.0)
    assert _horizontal_gap(a, b) == pytest.approx(5.0, abs=0.01)
    box = Box((0.0, 10.0, 0.0), (4.0, 2.0, 6.0))
    assert _horizontal_gap(a, box) == pytest.approx(8.5, abs=0.01)
    inner = Cylinder((0.0, 10.0, 3.0), 0.2, 1.0)
    assert _horizontal_gap(inner, box) < 0.0


@pytest.mark.parametrize("kwargs", [{"classes": ("urbn",)}, {"ground_z_m": (0.5, 3.0)},
                                    {"ground_z_m": (8.0, 3.0)}, {"urban_poles": (0, 30)},
                                    {"urban_spheres": (0, 2)}, {"urban_min_gap_m": -1.0}])
def test_invalid_urban_config(kwargs):
    with pytest.raises(ValueError):
        GeneratorConfig(**kwargs)


def test_default_encounters_identical_to_main():
    encs = [e for seed in (0, 2026) for e in generate_encounters(30, seed)]
    assert _hash(encs) == DEFAULT_HASH


def test_reference_keeps_only_the_ground(urban):
    e = urban[0]
    ref = e.reference().scenario()
    assert ref.obstacles == () and ref.statics == (e.scenario().ground,)
    plain = generate_encounters(1, 0)[0]
    assert plain.reference().scenario().statics == ()
