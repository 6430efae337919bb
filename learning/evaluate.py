"""Entry point: `python -m learning.evaluate` runs learning.eval.evaluate."""

from learning.eval.evaluate import main

if __name__ == "__main__":
    raise SystemExit(main())
