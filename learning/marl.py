"""Entry point: `python -m learning.marl` runs learning.training.marl."""

from learning.training.marl import main

if __name__ == "__main__":
    raise SystemExit(main())
