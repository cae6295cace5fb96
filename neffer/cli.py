"""The ``neffer`` command's front door: ``--version`` and ``--help`` answered without importing
torch or composing a config (under a second), everything else handed to the Hydra app
(:func:`neffer.app.main`).

The help is the app's own template (``hydra.help.template`` of ``conf/config.yaml``), each
``${neffer_options:<group>}`` in it filled with the group's options as the config tree (and a
``--config-dir``) has them, the one the command line (or the defaults list) selects marked
``*``; ``hydra/launcher`` also lists Hydra's own launcher and its installed plugins'.
"""

from __future__ import annotations

import re
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

__all__ = ["group_files", "help_text", "main", "options_line", "version"]

HELP_FLAGS = ("--help", "-h")
CONFIG_DIR_FLAGS = ("--config-dir", "-cd")
_OPTIONS = re.compile(r"\$\{neffer_options:([\w/]+)\}")


def version() -> str:
    """neffer's version: the installed distribution's, else the package's own."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("neffer")
    except PackageNotFoundError:  # a source checkout put on sys.path, never installed
        import neffer

        return neffer.__version__


def config_dirs_of(args: Sequence[str]) -> list[Path]:
    """The ``--config-dir`` folders of a command line."""
    dirs, it = [], iter(args)
    for a in it:
        if a in CONFIG_DIR_FLAGS:
            dirs.append(Path(next(it, ".")))
        elif a.startswith("--config-dir="):
            dirs.append(Path(a.split("=", 1)[1]))
    return dirs


def group_files(config_dirs: Sequence[Path] = ()) -> dict[str, list[str]]:
    """Every config group (``cnn``, ``world/sensors``, ``hydra/launcher``) of the shipped tree
    and the ``config_dirs`` -> its options (files; the schemas ``base_*`` left out)."""
    from neffer.config.tree import CONF_DIR

    groups: dict[str, set[str]] = {}
    for root in (Path(str(CONF_DIR)), *map(Path, config_dirs)):
        for path in root.rglob("*.yaml"):
            group = path.parent.relative_to(root).as_posix()
            if group != "." and not path.stem.startswith("base_"):
                groups.setdefault(group, set()).add(path.stem)
    return {g: sorted(o) for g, o in groups.items()}


def _launchers() -> set[str]:
    """Hydra's own launcher and those its installed plugins register (light imports: the
    plugins' config modules, not the launchers)."""
    import importlib
    import pkgutil

    names = {"basic"}
    try:
        import hydra_plugins
        from hydra.core.config_store import ConfigStore
    except ImportError:
        return names
    for mod in pkgutil.iter_modules(hydra_plugins.__path__):
        for sub in ("config", "_config"):
            try:
                importlib.import_module(f"hydra_plugins.{mod.name}.{sub}")
                break
            except ImportError:
                continue
    listed = ConfigStore.instance().list("hydra/launcher")
    return names | {n[:-len(".yaml")] for n in listed if n.endswith(".yaml")}


def _defaults(tree: dict) -> dict[str, str]:
    """The defaults list's group choices of the primary config."""
    out = {}
    for entry in tree.get("defaults", []):
        if isinstance(entry, dict):
            out.update({str(k): str(v) for k, v in entry.items()})
    return out


def options_line(names: Sequence[str], choice: str | None, width: int = 96,
                 indent: int = 17) -> str:
    """A group's options for the help, ``choice`` marked ``*``, wrapped at ``width`` columns
    with ``indent`` before each line but the first (the template indents that one)."""
    text = ", ".join(f"{n}*" if n == choice else n for n in names) or "(none)"
    pad = " " * indent
    return textwrap.fill(text, width=width, initial_indent=pad, subsequent_indent=pad,
                         break_on_hyphens=False)[indent:]


def help_text(args: Sequence[str]) -> str:
    """The app's ``--help`` for the command line ``args`` (module docstring)."""
    import yaml

    from neffer.config.tree import CONF_DIR

    tree = yaml.safe_load((Path(str(CONF_DIR)) / "config.yaml").read_text())
    template = tree["hydra"]["help"]["template"]
    groups = group_files(config_dirs_of(args))
    chosen = {"hydra/launcher": "basic", **_defaults(tree)}
    for a in args:
        key, sep, value = a.partition("=")
        if sep and not a.startswith("-"):
            chosen[key.lstrip("+")] = value

    def fill(m: re.Match) -> str:
        group = m.group(1)
        names = set(groups.get(group, []))
        if group == "hydra/launcher":
            names |= _launchers()
        return options_line(sorted(names), chosen.get(group))
    return _OPTIONS.sub(fill, template).rstrip("\n")


def main() -> object:
    """``python -m neffer`` / ``neffer``: ``--version`` and ``--help`` here, the rest by the
    Hydra app."""
    args = sys.argv[1:]
    if "--version" in args:
        print(f"neffer {version()}")
        return None
    if any(a in HELP_FLAGS for a in args):
        print(help_text(args))
        sys.exit(0)
    from neffer.app import main as app_main

    return app_main()
