"""Atomic writes for the layers above hjreach: the project's one write-then-rename
(`hjreach.atomic`, which stands alone beneath everything), by the name the core gives it."""

from hjreach.atomic import replacing, save_figure, write_bytes, write_text

__all__ = ["replacing", "save_figure", "write_bytes", "write_text"]
