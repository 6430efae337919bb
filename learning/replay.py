"""Entry point: `python -m learning.replay` runs learning.eval.replay."""

from learning.eval.replay import main

if __name__ == "__main__":
    raise SystemExit(main())
