"""``python -m neffer``: the Hydra app (neffer.app)."""

from neffer.app import main

if __name__ == "__main__":
    main()
