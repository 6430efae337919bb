"""Entry point: `python -m learning.export` runs learning.deploy.export."""

from learning.deploy.export import main

if __name__ == "__main__":
    raise SystemExit(main())
