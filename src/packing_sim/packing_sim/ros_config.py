"""A node's config as ROS parameters: one flattened parameter per config field.

Every node declares `config_file` (the suite's YAML such as
config/packing.yaml; empty: the built-in defaults) and then each config field
under its dotted name (`box.resolution`, `sim.position_tolerance`,
`objective.alpha`, `top_k`, ...) with the file's value as default, so
`--ros-args -p box.resolution:=100` overrides a single field. The parameters
are read once at start-up (read-only afterwards) and checked like the YAML file.
"""
from __future__ import annotations

import array
import dataclasses
from typing import Any, Mapping, Sequence

from packing_sim.config import ConfigError, SceneConfig, config_from_dict, load_config

CONFIG_FILE_PARAMETER = "config_file"


def flatten_config(config: SceneConfig) -> dict[str, Any]:
    """{dotted field name: value} of every config field; tuples become lists (ROS arrays)."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, section: Any) -> None:
        for field in dataclasses.fields(section):
            value = getattr(section, field.name)
            name = f"{prefix}{field.name}"
            if dataclasses.is_dataclass(value):
                walk(f"{name}.", value)
            else:
                flat[name] = list(value) if isinstance(value, tuple) else value

    walk("", config)
    return flat


def unflatten_config(values: Mapping[str, Any], config_type: type = SceneConfig) -> Any:
    """The `config_type` of {dotted field name: value}; missing fields keep their defaults.

    Raises ConfigError for an unknown name or a value of the wrong kind.
    """
    nested: dict[str, Any] = {}
    for name, value in values.items():
        *sections, key = name.split(".")
        target = nested
        for section in sections:
            target = target.setdefault(section, {})
            if not isinstance(target, dict):
                raise ConfigError(f"parameter {name!r}: {section!r} is a field, not a section")
        target[key] = list(value) if isinstance(value, (list, tuple, array.array)) else value
    return config_from_dict(nested, config_type)


def declare_config_parameters(
    node: Any, config_type: type, partial: bool = False, sections: Sequence[str] | None = None
) -> Any:
    """Declare `config_file` and the fields of `config_type` on an rclpy node; the resulting config.

    `partial`: the file may hold sections of other nodes (the sim node reads only
    the scene's); they are neither declared nor checked here. `sections`: only
    the fields of these top-level sections (or top-level fields) become
    parameters, the ones the node reads; the others keep the file's values.

    Raises ConfigError when the file or an overridden value is malformed.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    config_file = node.declare_parameter(
        CONFIG_FILE_PARAMETER,
        "",
        ParameterDescriptor(
            description="suite config YAML (e.g. config/packing.yaml); empty: built-in defaults. "
            "Each field is also a parameter of its own (box.resolution, objective.alpha, ...)",
            read_only=True,
        ),
    ).value
    base = load_config(config_file or None, config_type, partial)
    values = {}
    for name, default in flatten_config(base).items():
        if sections is not None and name.split(".")[0] not in sections:
            values[name] = default
            continue
        descriptor = ParameterDescriptor(
            description=f"config field {name} (metres, radians, seconds); default from "
            f"{config_file or 'the built-in defaults'}",
            read_only=True,
            dynamic_typing=True,
        )
        values[name] = node.declare_parameter(name, default, descriptor).value
    return unflatten_config(values, config_type)


def declare_node_parameter(node: Any, name: str, default: Any, description: str) -> Any:
    """Declare one read-only node-specific parameter and return its value."""
    from rcl_interfaces.msg import ParameterDescriptor

    descriptor = ParameterDescriptor(description=description, read_only=True)
    return node.declare_parameter(name, default, descriptor).value
