"""Entry point: `python -m learning.finetune` runs learning.training.finetune."""

from learning.training.finetune import main

if __name__ == "__main__":
    raise SystemExit(main())
