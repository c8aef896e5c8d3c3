"""Node parameters -> a validated configuration, for every lvnav node (no ROS import).

A node takes every configuration key by its dotted name (``gps.mode``, ...;
``lvnav_sim/config/schema.yaml``) plus ``preset``, ``config_file`` and ``seed``; windows
(``gps.outages``) come as a YAML string or a flat double array ``[start, end, ...]``.
:func:`parameter_values` reads what a node was given through rclpy's public API (the
node declares its overrides with ``automatically_declare_parameters_from_overrides``);
:func:`config_from_parameters` turns it into a :class:`lvnav_sim.config.Config`.
"""

from __future__ import annotations

from typing import Any

from lvnav_sim.config import Config, ConfigError, load_config, schema

__all__ = ['NODE_PARAMETERS', 'ROS_PARAMETERS', 'config_from_parameters', 'parameter_values']

#: Parameters a node takes besides the configuration keys (``sim_node``'s).
NODE_PARAMETERS = ('preset', 'config_file', 'seed', 'wait_for_subscribers',
                   'wait_for_topics', 'wait_timeout_s')
#: Parameters rclpy declares on every node.
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def parameter_values(node: Any) -> dict[str, Any]:
    """``{name: value}`` of every parameter declared on ``node`` (an ``rclpy`` Node that
    declared its overrides), by ``Node.get_parameters_by_prefix('')``."""
    return {name: p.value for name, p in node.get_parameters_by_prefix('').items()}


def _param_to_config_value(key: str, value: Any) -> Any:
    """A ROS parameter value -> what the configuration accepts for ``key``."""
    spec = schema().get(key)
    if spec is not None and spec['type'] == 'windows' and isinstance(value, list | tuple):
        flat = list(value)
        if len(flat) % 2:
            raise ConfigError(f'{key}: a flat window list needs pairs [start, end, ...], '
                              f'got {len(flat)} numbers')
        return [flat[i:i + 2] for i in range(0, len(flat), 2)]
    return value


def _check_known(overrides: dict[str, Any], table: dict[str, Any]) -> None:
    unknown = sorted(k for k in overrides if k not in table
                     and k not in NODE_PARAMETERS and k not in ROS_PARAMETERS)
    if unknown:
        close = [t for t in table if t.split('.')[-1] == unknown[0].split('.')[-1]]
        hint = f' (did you mean {", ".join(close)}?)' if close else ''
        raise ConfigError(f'unknown configuration key {unknown[0]!r}{hint}')


def config_from_parameters(overrides: dict[str, Any]) -> tuple[Config, dict[str, Any]]:
    """``(cfg, given)`` from the node's parameters (``given``: the configuration keys set,
    as the configuration reads them); raises ConfigError naming the parameter."""
    table = schema()
    _check_known(overrides, table)
    preset = overrides.get('preset') or None
    file = overrides.get('config_file') or None
    if preset is not None and not isinstance(preset, str):
        raise ConfigError(f'preset: expected a preset name, got {preset!r}')
    given = {k: _param_to_config_value(k, v) for k, v in overrides.items() if k in table}
    seed = overrides.get('seed', -1)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ConfigError(f'seed: expected an integer, got {seed!r}')
    if seed >= 0:
        given['run.seed'] = seed
    return load_config(preset=preset, overrides=given, file=file), given
