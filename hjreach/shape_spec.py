"""The short syntax of sets on the command line, and files of many shapes.

Axes are named by the system's state names; numbers may be written with pi and + - * /:

    circle(px=0, py=0, r=0.8)              within r of a point (a ball over the named axes)
    box(x=[-1, 1], y=[0, 2])               an axis-aligned box
    halfplane(x=1, y=-1, le=0.5)           the half-space 1*x - 1*y <= 0.5
    polygon(x=[0, 1, 0], y=[0, 0, 1])      a convex polygon, its vertices in order
    A | B, A & B, ~A                       union, intersection, complement (also union(A, B),
                                           intersection(A, B), complement(A))
    moving(A, t=[0, 5], x=[0, 2])          A translated along x by 0 at time-to-go 0 and by 2
                                           at 5 s, linearly between (held beyond)
    grown(A, by=0.1)                       A grown by a margin (a negative one shrinks it)
    near(px=ex, py=ey, r=0.8)              the point (px, py) within r of the point (ex, ey)

A file (.json or .toml) holds many shapes, their union: a JSON list, or a "shapes" list in
either format, each entry a string in this syntax or a shape's config (its "type" and fields).
The syntax is parsed, never evaluated: nothing but these names and numbers is accepted.
"""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

from hjreach.shapes import (
    Complement,
    Cylinder,
    Grown,
    HalfPlane,
    Intersection,
    Moving,
    Polygon,
    Proximity,
    Rectangle,
    Shape,
    Union,
    shape_from_config,
)

_OPS = {
    ast.Add: float.__add__,
    ast.Sub: float.__sub__,
    ast.Mult: float.__mul__,
    ast.Div: float.__truediv__,
}
FILE_SUFFIXES = (".json", ".toml")


def number(node) -> float:
    """A number, pi, or +-*/ of those: enough for bounds like -pi or pi/2, and nothing else."""
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
        if isinstance(node.value, bool):
            raise ValueError("not a number")
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        value = number(node.operand)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](number(node.left), number(node.right))
    raise ValueError("not a number")


def floats(text: str) -> tuple[float, ...]:
    """Comma-separated numbers in the syntax of `number`."""
    out = []
    for item in text.split(","):
        try:
            out.append(number(ast.parse(item.strip(), mode="eval").body))
        except (SyntaxError, ValueError, ZeroDivisionError):
            raise ValueError(f"{item.strip()!r} is not a number (numbers, pi, + - * /)") from None
    return tuple(out)


class _Bad(ValueError):
    pass


def parse(text: str, names) -> Shape:
    """The shape `text` describes, over the axes `names` (the system's state names)."""
    names = tuple(names)
    try:
        tree = ast.parse(text.strip(), mode="eval").body
        return _shape(tree, names)
    except SyntaxError:
        raise ValueError(
            f"shape {text!r}: not valid syntax (see python -m hjreach solve -h)"
        ) from None
    except (_Bad, ZeroDivisionError) as exc:
        raise ValueError(f"shape {text!r}: {exc}") from None
    except ValueError as exc:  # a shape's own check (a radius <= 0, a concave polygon ...)
        raise ValueError(f"shape {text!r}: {exc}") from None


def _shape(node, names) -> Shape:
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr | ast.BitAnd):
        left, right = _shape(node.left, names), _shape(node.right, names)
        return left | right if isinstance(node.op, ast.BitOr) else left & right
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Invert):
        return Complement(_shape(node.operand, names))
    if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)):
        raise _Bad(f"expected a shape such as circle(...), got {ast.unparse(node)!r}")
    kind = node.func.id
    builders = {
        "circle": _circle,
        "ball": _circle,
        "box": _box,
        "halfplane": _halfplane,
        "polygon": _polygon,
        "moving": _moving,
        "grown": _grown,
        "near": _near,
    }
    if kind in ("union", "intersection"):
        _no_keywords(node, kind)
        parts = tuple(_shape(a, names) for a in node.args)
        return (Union if kind == "union" else Intersection)(parts)
    if kind == "complement":
        _no_keywords(node, kind)
        if len(node.args) != 1:
            raise _Bad("complement(...) takes one shape")
        return Complement(_shape(node.args[0], names))
    if kind not in builders:
        known = ", ".join([*builders, "union", "intersection", "complement"])
        raise _Bad(f"unknown shape {kind!r}; known: {known}")
    if kind not in ("moving", "grown") and node.args:
        raise _Bad(f"{kind}(...) takes NAME=VALUE arguments only")
    return builders[kind](node, names)


def _no_keywords(node, kind):
    if node.keywords:
        raise _Bad(f"{kind}(...) takes shapes, not NAME=VALUE")


def _keywords(node, names, extra=()) -> tuple[dict, dict]:
    """(per axis: {dim: value node}, the named extras: {name: value node})."""
    axes, other = {}, {}
    for kw in node.keywords:
        if kw.arg is None:
            raise _Bad("** is not accepted")
        if kw.arg in extra:
            other[kw.arg] = kw.value
        elif kw.arg in names:
            axes[names.index(kw.arg)] = kw.value
        else:
            also = f" (and {', '.join(f'{e}=' for e in extra)})" if extra else ""
            raise _Bad(
                f"{node.func.id}: unknown axis {kw.arg!r}; this system's axes: "
                f"{', '.join(names)}{also}"
            )
    if not axes:
        raise _Bad(f"{node.func.id} names no axis (this system's: {', '.join(names)})")
    return dict(sorted(axes.items())), other


def _num(node, what) -> float:
    try:
        return number(node)
    except ValueError:
        raise _Bad(f"{what}: {ast.unparse(node)!r} is not a number") from None


def _list(node, what, length=None) -> list[float]:
    if not isinstance(node, ast.List | ast.Tuple):
        raise _Bad(f"{what}: expected a list [a, b, ...], got {ast.unparse(node)!r}")
    values = [_num(e, what) for e in node.elts]
    if length is not None and len(values) != length:
        raise _Bad(f"{what}: expected {length} numbers, got {len(values)}")
    return values


def _circle(node, names):
    axes, other = _keywords(node, names, ("r",))
    if "r" not in other:
        raise _Bad(f"{node.func.id} needs its radius r=")
    center = tuple(_num(v, f"{node.func.id} {names[d]}") for d, v in axes.items())
    return Cylinder(center, _num(other["r"], "circle r"), tuple(axes))


def _box(node, names):
    axes, _ = _keywords(node, names)
    bounds = [_list(v, f"box {names[d]}", 2) for d, v in axes.items()]
    return Rectangle(tuple(b[0] for b in bounds), tuple(b[1] for b in bounds), tuple(axes))


def _halfplane(node, names):
    axes, other = _keywords(node, names, ("le",))
    if "le" not in other:
        raise _Bad("halfplane needs its offset le= (the set normal . x <= le)")
    normal = tuple(_num(v, f"halfplane {names[d]}") for d, v in axes.items())
    return HalfPlane(normal, _num(other["le"], "halfplane le"), tuple(axes))


def _polygon(node, names):
    axes, _ = _keywords(node, names)
    if len(axes) != 2:
        raise _Bad("polygon lies in two axes: name two, each with its vertices' coordinates")
    (a, xs), (b, ys) = ((d, _list(v, f"polygon {names[d]}")) for d, v in axes.items())
    if len(xs) != len(ys):
        raise _Bad(f"polygon: {len(xs)} {names[a]} values but {len(ys)} {names[b]} values")
    return Polygon(tuple(zip(xs, ys, strict=True)), (a, b))


def _near(node, names):
    """near(px=ex, py=ey, r=0.8): the axes px, py of one point within r of ex, ey of another."""
    axes, other = _keywords(node, names, ("r",))
    if "r" not in other:
        raise _Bad("near needs its radius r=")
    second = []
    for d, v in axes.items():
        if not (isinstance(v, ast.Name) and v.id in names):
            raise _Bad(
                f"near: {names[d]}= must name another axis ({', '.join(names)}), got "
                f"{ast.unparse(v)!r}"
            )
        second.append(names.index(v.id))
    return Proximity(tuple(axes), tuple(second), _num(other["r"], "near r"))


def _moving(node, names):
    if len(node.args) != 1:
        raise _Bad("moving(SHAPE, t=[...], AXIS=[...]) takes one shape")
    shape = _shape(node.args[0], names)
    axes, other = _keywords(node, names, ("t",))
    if "t" not in other:
        raise _Bad("moving needs its knots in time-to-go, t=[...]")
    times = _list(other["t"], "moving t")
    paths = [_list(v, f"moving {names[d]}", len(times)) for d, v in axes.items()]
    offsets = tuple(tuple(p[k] for p in paths) for k in range(len(times)))
    return Moving(shape, tuple(times), offsets, tuple(axes))


def _grown(node, names):
    if len(node.args) != 1 or [kw.arg for kw in node.keywords] != ["by"]:
        raise _Bad("grown(SHAPE, by=MARGIN) takes one shape and its margin")
    return Grown(_shape(node.args[0], names), _num(node.keywords[0].value, "grown by"))


def is_file(text: str) -> bool:
    return Path(text).suffix.lower() in FILE_SUFFIXES


def load(path, names) -> Shape:
    """The union of the shapes in a .json or .toml file (see the module docstring)."""
    path = Path(path)
    try:
        raw = path.read_text()
    except OSError as exc:
        raise ValueError(f"shape file {str(path)!r}: {exc.strerror}") from None
    try:
        if path.suffix.lower() == ".toml":
            import tomllib

            data = tomllib.loads(raw)
        else:
            data = json.loads(raw)
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ValueError(f"shape file {str(path)!r}: {exc}") from None
    entries = data.get("shapes") if isinstance(data, dict) else data
    if not isinstance(entries, list) or not entries:
        raise ValueError(
            f"shape file {str(path)!r}: needs a non-empty list of shapes (a JSON list, or "
            "'shapes = [...]')"
        )
    shapes = []
    for i, entry in enumerate(entries):
        where = f"shape file {str(path)!r}, entry {i}"
        if isinstance(entry, str):
            try:
                shapes.append(parse(entry, names))
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
        elif isinstance(entry, dict):
            try:
                shapes.append(shape_from_config(entry))
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{where}: {exc}") from None
        else:
            raise ValueError(f"{where}: expected a string or a table, got {entry!r}")
    return shapes[0] if len(shapes) == 1 else Union(tuple(shapes))


def read(texts, names) -> Shape | None:
    """The union of command-line values, each a shape in the syntax or a file of shapes."""
    shapes = [load(t, names) if is_file(t) else parse(t, names) for t in texts or ()]
    if not shapes:
        return None
    return shapes[0] if len(shapes) == 1 else Union(tuple(shapes))
