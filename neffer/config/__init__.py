"""The run's configuration: the config tree, its structured configs, and the blocks built from it.

- :mod:`neffer.config.tree`: where the config tree is (``conf/`` of the repository, the package
  ``neffer.conf`` of the wheel): :data:`CONF_DIR`, :data:`CONF_SEARCH_PATH`;
- :mod:`neffer.config.arenas`: the named arenas of the tree (:func:`load_arena`,
  :func:`arena_names`): the world is given their paths;
- :mod:`neffer.config.schemas`: one dataclass schema per config group (:data:`SCHEMAS`),
  generated from the block it configures, so each default lives once, in the block's code;
- :mod:`neffer.config.groups`: the schemas in Hydra's ConfigStore (:func:`register_configs`)
  and :func:`compose_config`, the tree composed as ``python -m neffer`` composes it;
- :mod:`neffer.config.components`: :func:`build`, every block of a run built and validated
  (:class:`ConfigError` names the key of a bad value), as :class:`Components`.

``build(compose_config("world.cone_half_angle=5"))`` gives the blocks of that run. The names
below load on first use: the schemas are made from the world's classes, so this package
imports no block until a name is asked.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CONF_DIR": "tree", "CONF_PACKAGE": "tree", "CONF_SEARCH_PATH": "tree",
    "SCHEMAS": "schemas", "TASK_SCHEMAS": "schemas", "RootSchema": "schemas",
    "compose_config": "groups", "register_configs": "groups", "to_plain": "groups",
    "Components": "components", "ConfigError": "components", "build": "components",
    "build_net": "components", "build_settle": "components", "checked": "components",
    "default_components": "components",
    "arena_names": "arenas", "arena_path": "arenas", "load_arena": "arenas",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
