"""Benchmark shards: one JSON file per finished (case, method) unit, so a rerun resumes.

Shards live in OUT/<key>/case<index>-<method>.json. The key hashes everything
that decides a unit's result besides its case index and method: the packing
config (resolution included), the set's models (name, source file and the
content key of the canonical mesh, so another objects folder or mesh scale
gives another key), set name, items per case, base seed and the case stream
(only when it is the training one: test shards keep their keys). Runs with other
arguments therefore never read each other's shards; the number of cases and
workers are not in the key, so a run with more cases reuses the finished ones.
OUT/<key>/key.json records the hashed inputs. A learned method's shards carry
its checkpoints' digests in their names (case0003-sp-hm@1a2b3c4d5e6f.json), so
a new checkpoint reruns only the methods that load it. Files are written atomically
(temporary file, then os.replace), so an interrupted run leaves no half shard.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from packing_sim.config import config_to_dict

from packing_planner.settings import PackingConfig
from packing_sim.mesh_cache import cache_key, read_json, write_json
from packing_sim.object_model import ObjectModel

SHARD_FORMAT = 1  # bump when a unit's row changes its fields or their meaning


def shard_inputs(
    config: PackingConfig, models: Sequence[ObjectModel], set_name: str, items: int, seed: int, split: str = "test"
) -> dict[str, Any]:
    """The JSON-ready inputs that decide every unit's result (hashed into the shard key)."""
    inputs = {
        "format": SHARD_FORMAT,
        "packing": config_to_dict(config),
        "set": set_name,
        "items": items,
        "seed": seed,
        "models": [
            [model.name, str(Path(model.source_path).resolve()), Path(model.mesh_path).name, model.difficulty]
            for model in models
        ],
    }
    if split != "test":
        inputs["split"] = split
    return inputs


class ShardStore:
    """The shard folder of one set of inputs under `out`."""

    def __init__(self, out: str | Path, inputs: dict[str, Any], versions: dict[str, str] | None = None) -> None:
        """versions: per learned method, a digest of its checkpoints (part of its shard names)."""
        self.versions = dict(versions or {})
        if Path(out).exists() and not Path(out).is_dir():
            raise ValueError(f"the shard folder {out} is a file; give --out a folder (new, or one of an earlier run)")
        self.key = cache_key("benchmark", inputs)[:16]
        self.folder = Path(out) / self.key
        if not (self.folder / "key.json").exists():
            write_json(self.folder / "key.json", inputs)

    def path(self, case: int, method: str) -> Path:
        """Where the unit's row is (or will be) written."""
        version = f"@{self.versions[method]}" if method in self.versions else ""
        return self.folder / f"case{case:04d}-{method}{version}.json"

    def load(self, case: int, method: str) -> dict[str, Any] | None:
        """The unit's row, or None when it has not finished."""
        return read_json(self.path(case, method))

    def save(self, case: int, method: str, row: dict[str, Any]) -> None:
        """Write the unit's row atomically."""
        write_json(self.path(case, method), row)
