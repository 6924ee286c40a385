"""The physics teachers walk HM's ranking and pick by what the simulator reports."""
from types import SimpleNamespace

import numpy as np
import pytest

from packing_planner.evaluation.episode import PolicyPlacer
from packing_planner.policies.methods import PLACEMENTS, make_method, node_placements
from packing_planner.policies.physics_teachers import CheckedHM, SettledHM
from packing_planner.policies.placement import HeightmapMinimization
from packing_planner.settings import HeuristicConfig, PackingConfig
from packing_sim.config import BoxSpec
from test_policies import cuboid

BOX = BoxSpec()
HEURISTICS = HeuristicConfig(teacher_candidates=5)


class ScriptedTrials:
    """try_place stub: candidate k (in call order) is stable when k is in `stable`; its settled sum is sums[k]."""

    def __init__(self, stable, sums=None):
        self.stable, self.sums, self.calls = set(stable), sums or {}, []

    def try_place(self, instance, position, quaternion):
        k = len(self.calls)
        self.calls.append(np.asarray(position))
        settled = np.zeros(BOX.shape, np.float32)
        settled[0, 0] = self.sums.get(k, 1.0) / BOX.pixel_size**2  # one pixel carries the whole sum (m^3)
        return SimpleNamespace(stable=k in self.stable), settled


def _scene():
    rng = np.random.default_rng(5)
    box = rng.uniform(0.0, 0.05, BOX.shape).astype(np.float32)
    return box, [cuboid(30, 40, 0.06, 0), cuboid(40, 30, 0.06, 1)]


def _hm_ranking(box, maps):
    return HeightmapMinimization(BOX, HEURISTICS).choose(box, maps).candidates


def test_hm_check_takes_the_first_stable_candidate_in_hm_order_and_stops_there():
    box, maps = _scene()
    trials = ScriptedTrials(stable={2, 3})
    choice = CheckedHM(BOX, HEURISTICS).choose_with_trials(box, maps, None, trials)
    ranking = _hm_ranking(box, maps)
    assert (choice.row, choice.col) == (ranking.row[2], ranking.col[2])
    assert len(trials.calls) == 3  # stopped at the first stable one
    # the action keeps the tried candidates, the choice highest
    assert np.array_equal(choice.candidates.row, ranking.row[:3]) and np.argmax(choice.candidates.score) == 2


def test_hm_settled_takes_the_stable_candidate_with_the_lowest_settled_sum():
    box, maps = _scene()
    trials = ScriptedTrials(stable={1, 3, 4}, sums={0: 0.001, 1: 0.009, 3: 0.004, 4: 0.006})
    choice = SettledHM(BOX, HEURISTICS).choose_with_trials(box, maps, None, trials)
    ranking = _hm_ranking(box, maps)
    assert (choice.row, choice.col) == (ranking.row[3], ranking.col[3])  # candidate 0 is lower but unstable
    assert len(trials.calls) == HEURISTICS.teacher_candidates
    scores = choice.candidates.score
    assert list(np.argsort(-scores)[:3]) == [3, 4, 1]  # stable by settled sum, then the unstable ones
    assert scores[0] > scores[2]  # unstable ones keep HM's order


@pytest.mark.parametrize("teacher", [CheckedHM, SettledHM])
def test_without_a_stable_candidate_the_teachers_fall_back_to_hm(teacher):
    box, maps = _scene()
    hm = HeightmapMinimization(BOX, HEURISTICS).choose(box, maps)
    choice = teacher(BOX, HEURISTICS).choose_with_trials(box, maps, None, ScriptedTrials(stable=()))
    assert (choice.row, choice.col, choice.z, choice.heightmaps.orientation.index) == (
        hm.row, hm.col, hm.z, hm.heightmaps.orientation.index)
    assert np.argmax(choice.candidates.score) == 0


def test_a_trial_that_fails_in_the_engine_counts_as_unstable():
    from packing_sim.simulator import SimulationError

    class FailingFirst(ScriptedTrials):
        def try_place(self, instance, position, quaternion):
            if not self.calls:
                self.calls.append(np.asarray(position))
                raise SimulationError("sim_node: broken mesh")
            return super().try_place(instance, position, quaternion)

    box, maps = _scene()
    trials = FailingFirst(stable={1})
    choice = CheckedHM(BOX, HEURISTICS).choose_with_trials(box, maps, None, trials)
    ranking = _hm_ranking(box, maps)
    assert (choice.row, choice.col) == (ranking.row[1], ranking.col[1]) and len(trials.calls) == 2


def test_teachers_need_a_simulator_and_are_no_worker_node_default():
    policy = make_method("bbox+hm-check", PackingConfig())[1]
    with pytest.raises(ValueError, match="give it the simulator"):
        PolicyPlacer(policy, {}, BOX.pixel_size)
    with pytest.raises(TypeError, match="choose_with_trials"):
        policy.choose(*_scene())
    assert {"hm-check", "hm-settled"} <= set(PLACEMENTS) and not {"hm-check", "hm-settled"} & set(node_placements())
    with pytest.raises(ValueError, match="teacher_candidates"):
        SettledHM(BOX, HeuristicConfig(teacher_candidates=0))



def test_a_teacher_plans_a_real_case_and_its_trials_leave_no_trace(make_model):
    import trimesh

    from packing_planner.evaluation.planning import plan_case
    from packing_sim.object_model import ObjectInstance

    shapes = [trimesh.creation.box(extents=e) for e in ((0.12, 0.08, 0.06), (0.07, 0.07, 0.07), (0.16, 0.1, 0.03))]
    for shape in shapes:
        shape.apply_translation((0, 0, shape.extents[2] / 2))
    models = [make_model(f"shape{i}", shape) for i, shape in enumerate(shapes)]
    case = [ObjectInstance(i, models[i % 3], 1.0) for i in range(8)]
    config = PackingConfig(heuristics=HeuristicConfig(teacher_candidates=3))
    result = plan_case(config, case, "bbox+hm-settled", seed=0, set_name="shapes")
    try:
        assert result.plan.metrics.packed == 8 and result.plan.metrics.stability == 1.0
        assert result.simulator.placed_count == 8  # only the real placements are in the scene
    finally:
        result.simulator.close()



def test_hm_check_prefers_a_stable_candidate_even_when_hm_scores_differ_by_more_than_the_penalty():
    rng = np.random.default_rng(2)
    box = rng.uniform(0.0, 0.12, BOX.shape).astype(np.float32)
    maps = [cuboid(90, 90, 0.1, 0), cuboid(30, 60, 0.05, 1)]
    many = HeuristicConfig(teacher_candidates=2000)
    ranking = HeightmapMinimization(BOX, many).choose(box, maps).candidates
    k = int(np.flatnonzero(ranking.score[0] - ranking.score > 1.0)[0])  # HM's sums differ by more than 1 here
    assert k < many.teacher_candidates
    choice = CheckedHM(BOX, many).choose_with_trials(box, maps, None, ScriptedTrials(stable={k}))
    assert (choice.row, choice.col) == (ranking.row[k], ranking.col[k])
