"""Where the URDF and config files are, in a source checkout or a colcon install."""

from __future__ import annotations

import copy
from pathlib import Path

import yaml

from msg_defs.errors import ConfigError

PACKAGE = "ldog"


def package_root() -> Path:
    """The folder that holds ``urdf/`` and ``config/``.

    A source checkout (editable install) is preferred, so edits to config apply at
    once; otherwise the ament share folder of a colcon install.
    """
    source = Path(__file__).resolve().parent.parent
    if (source / "urdf").is_dir() and (source / "config").is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except Exception as exc:
        raise ConfigError(f"cannot find the {PACKAGE} resources (urdf/, config/): {exc}") from exc


def urdf_path() -> Path:
    return package_root() / "urdf" / "littledog.urdf"


def config_path(name: str) -> Path:
    """Path of ``config/<name>`` (``name`` without a suffix means ``<name>.yaml``)."""
    file = name if Path(name).suffix else f"{name}.yaml"
    return package_root() / "config" / file


_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's loader when PyYAML has it (the same documents, ~10x faster than pure Python)."""
_yaml_cache: dict[tuple[str, int, int], dict] = {}


def load_yaml(path: Path | str) -> dict:
    """Read a YAML mapping; a missing or malformed file raises ConfigError.

    Parsed files are cached per process by (path, modification time, size), and every
    caller gets its own copy: a batch of trials reads the same config files hundreds of times.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    data = _yaml_cache.get(key)
    if data is None:
        try:
            data = yaml.load(path.read_text(), Loader=_YAML_LOADER)
        except yaml.YAMLError as exc:
            raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
        if not isinstance(data, dict):
            raise ConfigError(f"config file {path} must hold a mapping, not {type(data).__name__}")
        _yaml_cache[key] = data
    return copy.deepcopy(data)


def node_parameters(file: str, node: str) -> dict:
    """The ``<node>: ros__parameters:`` mapping of ``config/<file>.yaml``."""
    data = load_yaml(config_path(file))
    try:
        params = data[node]["ros__parameters"]
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"config/{file}.yaml has no '{node}: ros__parameters:' section") from exc
    if not isinstance(params, dict):
        raise ConfigError(f"config/{file}.yaml: {node}.ros__parameters must be a mapping")
    return params
