"""``python -m neffer``: the ``neffer`` command (``neffer.cli``: ``--version`` and ``--help`` at
once, the rest by the Hydra app, ``neffer.app``)."""

from neffer.cli import main

if __name__ == "__main__":
    main()
