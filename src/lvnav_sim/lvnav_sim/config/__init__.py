"""The lvnav system description: one YAML tree, validated into a frozen ``Config``.

The schema (``schema.yaml`` beside this file) is the one definition of every key: type,
unit, thesis symbol and source, allowed range, default. Presets
(``presets/NAME.yaml``) and ``--set key=value`` edits override the defaults, in that
order. Values may carry a unit (``"30 deg/h"``), converted with pint to the key's unit.

    cfg = load_config(preset='sa-on', overrides={'gps.mode': 'dgps'})
    cfg['gyro.noise_rms_rad_s']   # -> 0.000471 (SI, the key's unit)
    text = cfg.to_yaml()          # stored in every bag; Config.from_yaml(text) reads it
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Hashable, Iterator, Mapping
from functools import lru_cache
from importlib import resources
from typing import Any

import yaml

from lvnav_sim.errors import LvnavSimError

__all__ = [
    'Config',
    'ConfigError',
    'derived',
    'list_presets',
    'load_config',
    'parse_set_arguments',
    'schema',
]


class ConfigError(LvnavSimError, ValueError):
    """A configuration that cannot be used: the message names the key and what is allowed."""


@lru_cache(maxsize=1)
def schema() -> dict[str, dict[str, Any]]:
    """The key -> specification table of ``schema.yaml``."""
    text = resources.files(__package__).joinpath('schema.yaml').read_text(encoding='utf-8')
    table = yaml.safe_load(text)
    for spec in table.values():  # YAML 1.1 reads '1.0e7' as a string
        for bound in ('min', 'max', 'default'):
            if spec['type'] == 'float' and isinstance(spec.get(bound), str):
                spec[bound] = float(spec[bound])
    return table


@lru_cache(maxsize=1)
def _units():
    import pint

    ureg = pint.UnitRegistry()
    ureg.define('pulse = [] = pulses')
    return ureg


def list_presets() -> list[str]:
    """Names of the bundled presets."""
    folder = resources.files(__package__).joinpath('presets')
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith('.yaml'))


def _preset_tree(name: str) -> dict[str, Any]:
    """The preset's YAML tree, a copy of the one parsed once a process (~3 ms a parse,
    which a sweep paid every point; a copy: its lists end up in configs callers may
    change)."""
    return copy.deepcopy(_parsed_preset(name))


@lru_cache(maxsize=64)
def _parsed_preset(name: str) -> dict[str, Any]:
    path = resources.files(__package__).joinpath('presets', f'{name}.yaml')
    if not path.is_file():
        raise ConfigError(f'unknown preset {name!r}; available: {", ".join(list_presets())}')
    data = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
    if not isinstance(data, dict):
        raise ConfigError(f'preset {name!r} is not a mapping')
    data.pop('description', None)
    return data


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested mapping -> dotted keys. Leaves are values (lists stay lists)."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, dotted + '.'))
        else:
            flat[dotted] = value
    return flat


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys -> nested mapping."""
    tree: dict[str, Any] = {}
    for dotted, value in flat.items():
        node = tree
        *parents, leaf = dotted.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def _range_text(spec: Mapping[str, Any]) -> str:
    unit = spec.get('unit', '')
    lo, hi = spec.get('min'), spec.get('max')
    if lo is not None and hi is not None:
        return f'[{lo}, {hi}] {unit}'.rstrip()
    if lo is not None:
        return f'>= {lo} {unit}'.rstrip()
    if hi is not None:
        return f'<= {hi} {unit}'.rstrip()
    return f'any {spec["type"]}'


def _to_number(key: str, value: Any, spec: Mapping[str, Any]) -> float:
    """A number in the key's unit from a number or a 'value unit' string."""
    if isinstance(value, bool):
        raise ConfigError(f'{key}: expected a number in {spec.get("unit", "(no unit)")}, '
                          f'got {value!r}')
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise ConfigError(f'{key}: expected a number, got {value!r}')
    try:  # a bare number written as text ('1e-4': YAML 1.1 reads it as a string)
        return float(value)
    except ValueError:
        pass
    unit = spec.get('unit')
    ureg = _units()
    try:
        quantity = ureg.Quantity(value)
    except Exception as exc:  # pint raises many kinds for unparsable text
        raise ConfigError(f'{key}: cannot read {value!r} as a quantity ({exc})') from None
    if isinstance(quantity, int | float):
        return float(quantity)
    try:
        return float(quantity.to(unit).magnitude) if unit else float(quantity.to('').magnitude)
    except Exception:
        raise ConfigError(
            f'{key}: {value!r} has the wrong unit: expected {unit or "no unit"} '
            f'(allowed range {_range_text(spec)})') from None


def _validate_value(key: str, value: Any, spec: Mapping[str, Any]) -> Any:
    kind = spec['type']
    if kind == 'bool':
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
        raise ConfigError(f'{key}: expected true or false, got {value!r}')
    if kind == 'str':
        if not isinstance(value, str):
            raise ConfigError(f'{key}: expected a string, got {value!r}')
        return value
    if kind == 'enum':
        if value not in spec['values']:
            raise ConfigError(f'{key}: {value!r} is not one of {", ".join(spec["values"])}')
        return value
    if kind == 'windows':
        return _validate_windows(key, value, spec)
    if kind == 'int':
        if isinstance(value, bool) or not (
                isinstance(value, int) or (isinstance(value, str) and value.isdigit())):
            raise ConfigError(f'{key}: expected an integer, got {value!r}')
        number: float = int(value)
    else:
        number = _to_number(key, value, spec)
    if not math.isfinite(number):
        raise ConfigError(f'{key}: must be finite, got {value!r} '
                          f'(allowed range {_range_text(spec)})')
    lo, hi = spec.get('min'), spec.get('max')
    if (lo is not None and number < lo) or (hi is not None and number > hi):
        raise ConfigError(f'{key}: {value!r} is out of range; allowed range {_range_text(spec)}')
    return number


def _validate_windows(key: str, value: Any, spec: Mapping[str, Any]) -> tuple:
    if isinstance(value, str):
        value = yaml.safe_load(value)
    if value is None:
        return ()
    if not isinstance(value, list | tuple):
        raise ConfigError(f'{key}: expected a list of [start_s, end_s], got {value!r}')
    windows = []
    for item in value:
        if not (isinstance(item, list | tuple) and len(item) == 2):
            raise ConfigError(f'{key}: each window must be [start_s, end_s], got {item!r}')
        start, end = (_to_number(key, v, spec) for v in item)
        if not (math.isfinite(start) and math.isfinite(end) and 0 <= start < end):
            raise ConfigError(f'{key}: window {item!r} must satisfy 0 <= start_s < end_s')
        windows.append((start, end))
    return tuple(sorted(windows))


class Config(Mapping[str, Any]):
    """A validated, immutable system description: dotted key -> value (SI units)."""

    __slots__ = ('_derived', '_values', 'preset')

    def __init__(self, values: Mapping[str, Any], preset: str = '') -> None:
        self._values = dict(values)
        self.preset = preset
        self._derived: dict[Hashable, Any] = {}

    def derived(self, key: Hashable, make: Callable[[Config], Any]) -> Any:
        """``make(self)``, computed once per configuration (it never changes) and kept
        under ``key``: what a reader of every message builds from the same keys (a gyro's
        scale factor, a mount), read once instead of per message."""
        try:
            return self._derived[key]
        except KeyError:
            value = self._derived[key] = make(self)
            return value

    def __getitem__(self, key: str) -> Any:
        try:
            return self._values[key]
        except KeyError:
            raise KeyError(f'no configuration key {key!r}') from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f'Config(preset={self.preset!r}, {len(self)} keys)'

    def section(self, prefix: str) -> dict[str, Any]:
        """The keys under ``prefix.`` with the prefix removed."""
        cut = len(prefix) + 1
        return {k[cut:]: v for k, v in self._values.items() if k.startswith(prefix + '.')}

    def replace(self, **dotted: Any) -> Config:
        """A new Config with some keys changed (``cfg.replace(**{'gps.mode': 'dgps'})``)."""
        return build_config(self._values, dotted, preset=self.preset)

    def to_dict(self) -> dict[str, Any]:
        """Nested plain-Python tree (windows as lists)."""
        plain = {k: ([list(w) for w in v] if isinstance(v, tuple) else v)
                 for k, v in self._values.items()}
        tree = unflatten(plain)
        if self.preset:
            tree['preset'] = self.preset
        return tree

    def to_yaml(self) -> str:
        """The full resolved tree as YAML text (what bags store on ``/lvnav/config``)."""
        return yaml.safe_dump(self.to_dict(), sort_keys=True)

    @classmethod
    def from_yaml(cls, text: str) -> Config:
        """Read a tree written by :meth:`to_yaml` (or any partial tree over the defaults)."""
        try:
            tree = yaml.safe_load(text) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f'configuration is not valid YAML: {exc}') from None
        if not isinstance(tree, dict):
            raise ConfigError('configuration must be a mapping of keys')
        preset = tree.pop('preset', '') or ''
        return build_config({}, flatten(tree), preset=preset)


def derived(cfg: Mapping[str, Any], key: Hashable, make: Callable[[Any], Any]) -> Any:
    """``make(cfg)``: kept on ``cfg`` when it is a :class:`Config` (:meth:`Config.derived`,
    immutable), computed again for any other mapping (a ``ChainMap`` over a Config with a
    mount from /tf_static)."""
    if type(cfg) is Config:
        return cfg.derived(key, make)
    return make(cfg)


def build_config(base: Mapping[str, Any], overrides: Mapping[str, Any],
                 preset: str = '') -> Config:
    """Defaults, then ``base``, then ``overrides``; every key validated."""
    table = schema()
    values = {key: spec['default'] for key, spec in table.items()}
    for layer in (base, overrides):
        for key, value in layer.items():
            if key not in table:
                close = [k for k in table if k.split('.')[-1] == key.split('.')[-1]]
                hint = f' (did you mean {", ".join(close)}?)' if close else ''
                raise ConfigError(f'unknown configuration key {key!r}{hint}')
            values[key] = value
    checked = {key: _validate_value(key, values[key], table[key]) for key in table}
    return Config(checked, preset=preset)


def load_config(preset: str | None = None, overrides: Mapping[str, Any] | None = None,
                file: str | None = None) -> Config:
    """The configuration of a preset (and/or a YAML file), with ``overrides`` on top."""
    base: dict[str, Any] = {}
    if preset:
        base.update(flatten(_preset_tree(preset)))
    if file:
        try:
            with open(file, encoding='utf-8') as handle:
                tree = yaml.safe_load(handle) or {}
        except OSError as exc:
            raise ConfigError(f'cannot read configuration file {file}: {exc}') from None
        except yaml.YAMLError as exc:
            raise ConfigError(f'{file} is not valid YAML: {exc}') from None
        if not isinstance(tree, dict):
            raise ConfigError(f'{file} must hold a mapping of configuration keys')
        tree.pop('description', None)
        preset = preset or tree.pop('preset', '') or ''
        tree.pop('preset', None)
        base.update(flatten(tree))
    return build_config(base, overrides or {}, preset=preset or '')


def parse_set_arguments(items: list[str] | None) -> dict[str, Any]:
    """``['gps.mode=dgps', 'gyro.noise_rms_rad_s=1e-4']`` -> overrides, the one ``--set``
    parser of every command.

    Key and value are stripped; the value is read as a YAML scalar (numbers, booleans,
    lists, quoted unit strings), text YAML cannot read is kept as written. An empty value
    (``KEY=``) is YAML's empty value, ``None``, as ``key:`` in a configuration file; an
    empty string is ``KEY=''``. The last of repeated keys wins. ConfigError for an item
    without ``=`` or with an empty key.
    """
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = item.partition('=')
        key, raw = key.strip(), raw.strip()
        if not sep or not key:
            raise ConfigError(f'--set expects KEY=VALUE, got {item!r}')
        try:
            out[key] = yaml.safe_load(raw)
        except yaml.YAMLError:
            out[key] = raw
    return out
