"""Where the config tree is.

The Hydra configs live in ``conf/`` at the top of the repository; the wheel ships that tree as
the package ``neffer.conf`` (an editable install maps the same package onto ``conf/``).
:data:`CONF_DIR` is the tree as :mod:`importlib.resources` finds it, :data:`CONF_SEARCH_PATH`
the same place as Hydra's ``config_path`` takes it. Where ``neffer.conf`` does not import (a
source checkout put on ``sys.path`` by hand, never installed), both name the checkout's
``conf/`` directory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

__all__ = ["CONF_DIR", "CONF_PACKAGE", "CONF_SEARCH_PATH"]

CONF_PACKAGE = "neffer.conf"
"""The import name of the config tree."""


def _locate() -> tuple[Traversable, str]:
    try:
        return files(CONF_PACKAGE), f"pkg://{CONF_PACKAGE}"
    except ModuleNotFoundError:
        checkout = Path(__file__).resolve().parents[2] / "conf"
        return checkout, str(checkout)


CONF_DIR, CONF_SEARCH_PATH = _locate()
"""``CONF_DIR``: the config root (a ``pathlib.Path`` for an editable or a wheel install), e.g.
``CONF_DIR / "arena" / "training.yaml"``; ``CONF_SEARCH_PATH``: ``pkg://neffer.conf``, or the
checkout's ``conf/`` as an absolute path."""
