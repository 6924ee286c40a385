"""The learned worker (`pp`): the U-Net re-ranks HM's best candidates.

HM's search (all orientations at HM's resolution, legal placements only, exact
landing height at box resolution) proposes its top `candidates` placements (in
HM's order, or by J's C and P after placement for a worker whose `proposer` is
hm-j, as its teacher's were); the
U-Net scores the planes of their orientations (student_inputs) and the
highest-scored candidate is placed (its score plus the rank prior of a worker
distilled with one), or, for a worker trained on the
"stability" target, the first candidate in HM's order predicted stable (HM's
own choice when none is). So illegal cells are never chosen (only
legal candidates are scored) and z is Eq. 1 at full resolution. The object
heightmaps are of the geometry it was trained on (visual meshes or collision
shapes, kept in the checkpoint), whatever the config says, and the planes keep
the working resolution it was trained at (its factor scaled with the box
resolution: 100 x 100 planes at 100, 200 or 400 pixels a side). Inference runs
in torch.inference_mode, with bf16 autocast and channels_last where the CPU has
bf16 support, fp32 otherwise or when PACKING_FP32=1 (the tests).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from packing_sim.config import BoxSpec
from packing_sim.object_model import GEOMETRIES

from packing_planner.geometry.landing import landing_height_maps
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.learning.placement_net import PlacementUNet, bf16_supported
from packing_planner.learning.student_inputs import CHANNELS, KNOWN_CHANNELS, orientation_planes
from packing_planner.learning.training_io import factor_at, read_checkpoint
from packing_planner.policies.base import PlacementCandidates, PlacementChoice
from packing_planner.policies.methods import PLACEMENTS, CheckpointError
from packing_planner.policies.placement import HeightmapMinimization, proposed
from packing_planner.settings import CONTACT_PROPOSERS, HeuristicConfig, ObjectiveWeights


@dataclass(frozen=True)
class LoadedWorker:
    """A trained placement U-Net and how it was trained to be used."""

    net: PlacementUNet
    factor: int  # working resolution = box resolution / factor
    candidates: int  # HM candidates it re-ranks
    bf16: bool  # autocast to bfloat16 at inference
    path: Path
    target: str = "choice"  # "choice": the highest score wins; "stability": HM's first predicted stable
    rank_prior: tuple[float, ...] = ()  # added to the score of HM's k-th candidate (distillation's rank_prior)
    object_geometry: str = "visual"  # the object heightmaps it was trained on (and plans with)
    resolution: int = 200  # box heightmap pixels a side it was trained at
    channels: tuple[str, ...] = CHANNELS  # its input planes (student_inputs), in order
    proposer: str = "hm"  # whose ranking gives the candidates it re-ranks: HM's or hm-j's (placement.proposed)

    def factor_at(self, resolution: int) -> int:
        """The factor that gives the trained working resolution (planes' pixel size) at another box resolution."""
        return factor_at(self.factor, self.resolution, resolution)


def load_worker(path: Path) -> LoadedWorker:
    """Read a worker checkpoint (training checkpoint or the committed fp16 one); CheckpointError naming the file."""
    saved: Any = read_checkpoint(path, "worker")
    if not isinstance(saved, dict) or not {"model", "train_config", "channels"} <= set(saved):
        raise CheckpointError(f"worker checkpoint {path} is not a placement-worker checkpoint "
                              "(needs model, train_config, channels; write it with `packing train worker`)")
    channels = tuple(str(name) for name in saved["channels"])
    if not channels or not set(channels) <= set(KNOWN_CHANNELS):
        raise CheckpointError(f"worker checkpoint {path} was trained on input planes {channels}, "
                              f"this code builds {KNOWN_CHANNELS}: retrain it")
    train = saved["train_config"]
    net = PlacementUNet(len(channels), int(train["width"]))
    try:
        net.load_state_dict({name: tensor.float() for name, tensor in saved["model"].items()})
    except RuntimeError as err:
        raise CheckpointError(f"worker checkpoint {path} does not fit a U-Net of width {train['width']}: "
                              f"{str(err).splitlines()[0]}") from err
    bf16 = bf16_supported()
    net = net.eval().to(memory_format=torch.channels_last) if bf16 else net.eval()
    prior = tuple(float(v) for v in saved.get("rank_prior") or ())
    if not all(np.isfinite(prior)):
        raise CheckpointError(f"worker checkpoint {path} has a rank prior that is not finite: {prior}")
    geometry = saved.get("object_geometry", "visual")
    if geometry not in GEOMETRIES:
        raise CheckpointError(f"worker checkpoint {path} names object geometry {geometry!r}, not one of {GEOMETRIES}")
    proposer = str(train.get("proposer", "hm"))
    if proposer not in CONTACT_PROPOSERS:
        raise CheckpointError(f"worker checkpoint {path} names candidate proposer {proposer!r}, "
                              f"not one of {CONTACT_PROPOSERS}")
    return LoadedWorker(net, int(train["factor"]), int(train.get("candidates", 8)), bf16, Path(path),
                        str(train.get("target", "choice")), prior, geometry, int(saved.get("box_resolution", 200)),
                        channels, proposer)


def load_initial_worker(init: str, geometry: str) -> LoadedWorker:
    """The worker a training run starts from: "default" is the shipped checkpoint, else a file; refused when it
    was trained on other object heightmaps than this run's `geometry` (heightmaps.object_geometry)."""
    path = PLACEMENTS["pp"].checkpoint(None) if init == "default" else init
    if not path:
        raise ValueError("a worker to start from 'default': no shipped worker checkpoint; give its file")
    loaded = load_worker(Path(path))
    if loaded.object_geometry != geometry:
        raise ValueError(f"{path} was trained on {loaded.object_geometry} object heightmaps; this run's config has "
                         f"heightmaps.object_geometry {geometry!r}: use the config it was trained with")
    return loaded


def prior_logits(prior: Sequence[float], count: int) -> np.ndarray:
    """The prior's first `count` entries (ranks past its end get its smallest value); zeros without a prior."""
    prior = np.asarray(prior, dtype=np.float32)
    if prior.size == 0:
        return np.zeros(count, np.float32)
    return np.concatenate([prior, np.full(max(count - prior.size, 0), prior.min(), np.float32)])[:count]


class LearnedPlacement(HeightmapMinimization):
    """The paper's placement planning module, scoring HM's (or hm-j's) top candidates (method `bbox-pp`)."""

    name = "pp"

    def __init__(self, box: BoxSpec, heuristics: HeuristicConfig, worker: LoadedWorker,
                 weights: ObjectiveWeights) -> None:
        super().__init__(box, heuristics)
        self.worker = worker
        self.object_geometry = worker.object_geometry  # the episode builds its object heightmaps of this
        self._weights = weights  # hm-j's ranking, for a worker whose proposer is hm-j

    def _candidates(self, box_heightmap, heightmaps):
        candidates, pooled = super()._candidates(box_heightmap, heightmaps)
        return proposed(candidates, box_heightmap, self._box, self._factor, self._weights, self.worker.proposer), pooled

    def choose(self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]) -> PlacementChoice | None:
        choices = self.choices(box_heightmap, heightmaps)
        if not choices:
            return None
        scores = self.score(box_heightmap, choices)
        best = self.pick(scores)
        tried = PlacementCandidates(
            np.array([c.heightmaps.orientation.index for c in choices], dtype=np.int64),
            np.array([c.row for c in choices], dtype=np.int64),
            np.array([c.col for c in choices], dtype=np.int64),
            scores.astype(np.float64),
        )
        return replace(choices[best], score=float(scores[best]), candidates=tried)

    def choices(self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]) -> list[PlacementChoice]:
        """The proposer's first `worker.candidates` placements at box resolution, in its order (none if nothing is legal)."""
        candidates, pooled = self._candidates(box_heightmap, heightmaps)
        return [self._refine(box_heightmap, heightmaps, pooled, candidates, k)
                for k in range(min(self.worker.candidates, candidates.score.size))]

    def pick(self, scores: np.ndarray) -> int:
        """The index of the candidate to place, from their scores."""
        if self.worker.target == "stability":  # hm-check's rule with predicted stability
            stable = np.flatnonzero(scores > 0)
            return int(stable[0]) if stable.size else 0
        return int(np.argmax(scores))

    def score(self, box_heightmap: np.ndarray, choices: Sequence[PlacementChoice]) -> np.ndarray:
        """The U-Net's score of each candidate placement."""
        planes, cells = self.network_inputs(box_heightmap, choices)
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.worker.bf16):
            scores = self.worker.net.scores_at(planes, *cells.T).float().numpy()
        return scores + prior_logits(self.worker.rank_prior, len(choices))

    def network_inputs(self, box_heightmap: np.ndarray, choices: Sequence[PlacementChoice]
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """The planes of the candidates' orientations (N, channels, H, W) and each candidate's (plane, row, col)."""
        factor = self.worker.factor_at(self._box.resolution)
        orientations = list({id(c.heightmaps): c.heightmaps for c in choices}.values())
        slot = {id(o): i for i, o in enumerate(orientations)}
        landings = landing_height_maps(box_heightmap, [o.levels for o in orientations])
        planes = torch.from_numpy(np.stack([orientation_planes(box_heightmap, o, landing, self._box, factor,
                                                               self.worker.channels)
                                            for o, landing in zip(orientations, landings)]))
        if self.worker.bf16:
            planes = planes.to(memory_format=torch.channels_last)
        cells = torch.tensor([(slot[id(c.heightmaps)], c.row // factor, c.col // factor) for c in choices],
                             dtype=torch.int64).reshape(-1, 3)
        return planes, cells


def build_placement(config: Any, seed: int, worker: LoadedWorker) -> LearnedPlacement:
    """PolicyKind.build of `pp` (re-ranking at most heuristics.worker_candidates of HM's candidates where set)."""
    limit = config.heuristics.worker_candidates
    if limit:
        worker = replace(worker, candidates=min(limit, worker.candidates))
    return LearnedPlacement(config.box, config.heuristics, worker, config.objective)
