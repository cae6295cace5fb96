"""The named arenas of the config tree: ``conf/arena/<name>.yaml`` (in the wheel, the package
``neffer.conf``, found with :mod:`importlib.resources` through :data:`CONF_DIR`, so a plain
wheel install finds them too).

The world knows layouts, not names: :func:`load_arena` finds a name's file here and hands its
path to ``neffer.world.read_layout``. ``neffer.load_arena`` and ``neffer.arena_names`` are
these.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from neffer.config.tree import CONF_DIR
from neffer.world.layout import Layout, read_layout

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

__all__ = ["arena_names", "arena_path", "load_arena"]


def arena_names() -> list[str]:
    """Names of the shipped layouts, ``conf/arena/*.yaml`` (without ``.yaml``)."""
    return sorted(p.name[: -len(".yaml")] for p in (CONF_DIR / "arena").iterdir()
                  if p.name.endswith(".yaml") and p.is_file())


def arena_path(name: str) -> Traversable:
    """The file of the shipped arena ``name``; ``FileNotFoundError`` listing the known ones."""
    path = CONF_DIR / "arena" / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no arena layout {name!r} ({path}); known: {arena_names()}")
    return path


def load_arena(name: str | Path, *, robot_side: float | None = None) -> Layout:
    """Load and validate the shipped arena ``conf/arena/<name>.yaml``, or a YAML file given by
    its path (a name ending in ``.yaml`` / ``.yml``)."""
    if Path(name).suffix in (".yaml", ".yml"):
        if not Path(name).is_file():
            raise FileNotFoundError(f"no arena layout {str(name)!r} ({name}); known: "
                                    f"{arena_names()}")
        return read_layout(Path(name), robot_side=robot_side)
    return read_layout(arena_path(str(name)), robot_side=robot_side, name=str(name))
