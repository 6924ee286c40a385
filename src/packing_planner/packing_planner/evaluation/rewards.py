"""Rewards of the episode's steps: J(s) of a packing state and the change of its terms in one step.

J(s) is computed exactly as episode_metrics computes an episode's J: C and P
from the packed volume and the box heightmap, S the share of stable
placements so far, weights from config.objective; the empty box has J = 0. So
the dJ of an episode's steps add up to its final J.
"""
from __future__ import annotations

from dataclasses import dataclass

from packing_planner.settings import PackingConfig

from packing_planner.evaluation.metrics import ObjectiveTerms, objective_terms
from packing_planner.policies.state import PackingState


@dataclass(frozen=True)
class StepReward:
    """Reward terms of one step; the d_objective of an episode's steps add up to its J."""

    d_compactness: float  # change of C
    d_pyramidality: float  # change of P
    stability: float  # S of this placement: 1.0 stayed stable, 0.0 not (or not made)
    d_objective: float  # dJ = J(after) - J(before)


def state_objective(state: PackingState, config: PackingConfig) -> ObjectiveTerms:
    """J(s) and its terms, computed as episode_metrics does (the empty box: all 0)."""
    return objective_terms(state.packed_volume, state.box_heightmap, state.stable_flags, config)


def step_reward(state: PackingState, next_state: PackingState, config: PackingConfig) -> StepReward:
    """dC, dP, S of the step's placement and dJ between two consecutive states."""
    before, after = state_objective(state, config), state_objective(next_state, config)
    made = len(next_state.stable_flags) > len(state.stable_flags)
    return StepReward(
        after.compactness - before.compactness,
        after.pyramidality - before.pyramidality,
        float(made and next_state.stable_flags[-1]),
        after.objective - before.objective,
    )
