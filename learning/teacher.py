"""Entry point: `python -m learning.teacher` runs learning.training.teacher."""

from learning.training.teacher import main

if __name__ == "__main__":
    raise SystemExit(main())
