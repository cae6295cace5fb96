"""The Hydra config tree of neffer, imported as ``neffer.conf`` (``neffer.config.tree``)."""
