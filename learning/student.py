"""Entry point: `python -m learning.student` runs learning.training.student."""

from learning.training.student import main

if __name__ == "__main__":
    raise SystemExit(main())
