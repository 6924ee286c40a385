"""The YAML config mirrors the dataclass defaults, and bad files fail clearly."""
import math

import pytest

from packing_sim.config import ConfigError

from packing_planner.settings import PackingConfig, config_from_dict, load_config
from conftest import ROOT


def test_shipped_yaml_equals_builtin_defaults():
    assert load_config(ROOT / "config" / "packing.yaml") == PackingConfig()


def test_defaults_are_the_papers():
    config = PackingConfig()
    assert (config.box.length, config.box.width, config.box.height) == (0.40, 0.40, 0.30)
    assert config.box.resolution == 200 and config.box.pixel_size == pytest.approx(0.002)
    assert (config.objective.alpha, config.objective.beta, config.objective.gamma) == (0.75, 0.25, 0.25)
    assert config.sim.position_tolerance == 0.02 and config.sim.angle_tolerance == pytest.approx(math.pi / 6)
    assert config.top_k == 20 and config.cases.items == 50
    assert config.top_k_irregular == 30  # K widens while most objects are hard-shaped (config/fixed_k.yaml: 0)


def test_override_one_field_keeps_the_rest():
    config = config_from_dict({"box": {"resolution": 100}, "orientations": {"yaw_interval": math.pi / 4}})
    assert config.box.resolution == 100 and config.box.pixel_size == pytest.approx(0.004)
    assert config.box.height == 0.30
    assert config.orientations.yaw_interval == pytest.approx(math.pi / 4)


@pytest.mark.parametrize(
    "values, message",
    [
        ({"box": {"lenght": 0.4}}, "unknown key"),
        ({"box": {"resolution": "high"}}, "must be a number"),
        ({"orientations": {"yaw_interval": 1.0}}, r"must divide 2\*pi"),
        ({"box": {"height": -1.0}}, "positive"),
        ({"box": 3}, "must be a mapping"),
        ({"top_k": 0}, "at least 1"),
        ({"top_k_irregular": -1}, r"0 \(off\)"),
        ({"heuristics": {"manager_volume_bias": float("nan")}}, "manager_volume_bias=nan must be finite"),
    ],
)
def test_bad_values_name_the_problem(values, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(values)


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("box: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)


def test_the_collision_geometry_config_switches_both_heightmaps_and_nothing_else():
    from packing_planner.settings import HeightmapConfig, PackingConfig, load_config
    from packing_sim.config import SimConfig

    config = load_config(ROOT / "config" / "collision_geometry.yaml")
    assert config.sim == SimConfig(scan_geometry="collision")
    assert config.heightmaps == HeightmapConfig(object_geometry="collision")
    assert config == PackingConfig(sim=SimConfig(scan_geometry="collision"),
                                   heightmaps=HeightmapConfig(object_geometry="collision"))


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "config").glob("*.yaml")
                                        if not p.name.startswith("train_")))
def test_every_shipped_packing_config_loads(name):
    assert isinstance(load_config(ROOT / "config" / name), PackingConfig)


@pytest.mark.parametrize("name", ["wide_pool.yaml", "wide_pool_collision.yaml", "wide_pool_hm_j.yaml",
                                  "validation_blobs.yaml", "validation_blobs_hm_j.yaml"])
def test_training_and_validation_pools_hold_none_of_the_held_out_blobs(name):
    pool = load_config(ROOT / "config" / name).pool
    held_out = load_config(ROOT / "config" / "held_out_meshes.yaml").pool
    assert pool.pybullet_random_urdfs > 0
    # the pool takes blobs in folder order until it has enough, passing over broken ones (pybullet_data's
    # folder 168), so one folder of margin keeps the last one below the held-out folders
    assert pool.random_urdfs_skip + pool.pybullet_random_urdfs + 1 <= held_out.random_urdfs_skip


# configs that copy sections of others (one --config per run): each copied section must stay its source's
_COPIED_SECTIONS = {
    "held_out_meshes_bestfit05.yaml": {"pool": "held_out_meshes.yaml", "heuristics": "bestfit_volume05.yaml"},
    "held_out_collision_objects.yaml": {"pool": "held_out_meshes.yaml", "heightmaps": "collision_objects.yaml"},
    "wide_pool.yaml": {"heuristics": "bestfit_volume05.yaml"},
    "wide_pool_hm_j.yaml": {"pool": "wide_pool_collision.yaml", "heightmaps": "collision_objects.yaml",
                            "heuristics": "contact_proposed_by_hm_j.yaml"},
    "validation_blobs_hm_j.yaml": {"pool": "validation_blobs.yaml", "heightmaps": "validation_blobs.yaml",
                                   "heuristics": "contact_proposed_by_hm_j.yaml"},
    "contact_proposed_by_hm_j.yaml": {"heightmaps": "collision_objects.yaml"},
}


@pytest.mark.parametrize("name", sorted(_COPIED_SECTIONS))
def test_combined_configs_copy_their_sources_sections_unchanged(name):
    combined = load_config(ROOT / "config" / name)
    for section, source in _COPIED_SECTIONS[name].items():
        assert getattr(combined, section) == getattr(load_config(ROOT / "config" / source), section), section


@pytest.mark.parametrize("heuristics, message", [({"contact_proposer": "packit"}, "contact_proposer"),
                                                 ({"objective_candidates": -1}, "objective_candidates")])
def test_bad_candidate_proposals_are_config_errors(heuristics, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict({"heuristics": heuristics})
