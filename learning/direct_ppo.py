"""Entry point: `python -m learning.direct_ppo` runs learning.training.direct_ppo."""

from learning.training.direct_ppo import main

if __name__ == "__main__":
    raise SystemExit(main())
