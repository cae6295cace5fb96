"""The config groups in Hydra: the schemas in its ConfigStore, and composing the config tree.

:func:`register_configs` stores every schema of :mod:`neffer.config.schemas` as
``base_<name>`` in its group, where the group files of the tree name it in their defaults
list. :func:`compose_config` composes the tree as ``python -m neffer`` does, for scripts,
notebooks and tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, ListConfig, OmegaConf

from neffer.config.schemas import SCHEMAS, TASK_SCHEMAS, RootSchema
from neffer.config.tree import CONF_SEARCH_PATH

__all__ = ["compose_config", "register_configs", "to_plain"]


def register_configs() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent)."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=RootSchema)
    for group, schema in SCHEMAS.items():
        cs.store(group=group, name=f"base_{group}", node=schema)
    for option, schema in TASK_SCHEMAS.items():
        cs.store(group="task", name=f"base_{option}", node=schema)


def compose_config(*overrides: str, hydra_node: bool = False,
                   config_dirs: Sequence[str | Path] = ()) -> DictConfig:
    """The config tree with command-line style overrides, composed as ``python -m neffer``
    composes it; ``hydra_node`` keeps Hydra's own ``hydra`` node (launchers, run dirs);
    ``config_dirs``: extra config directories searched first (``--config-dir``)."""
    from hydra import compose, initialize_config_dir, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    GlobalHydra.instance().clear()
    if CONF_SEARCH_PATH.startswith("pkg://"):
        init = initialize_config_module(config_module=CONF_SEARCH_PATH[len("pkg://"):],
                                        version_base="1.3")
    else:
        init = initialize_config_dir(config_dir=CONF_SEARCH_PATH, version_base="1.3")
    with init:
        uris = ",".join(Path(d).resolve().as_uri() for d in config_dirs)
        extra = [f"hydra.searchpath=[{uris}]"] if config_dirs else []
        return compose(config_name="config", overrides=[*extra, *overrides],
                       return_hydra_config=hydra_node)


def to_plain(cfg: Any) -> Any:
    """A DictConfig / ListConfig as plain Python containers (resolved); other values as given."""
    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg
