"""One validation layer for every file and option (DESIGN section 1, "Errors").

Every reader of a configuration file (robot, team, poses, sweep spec, map YAML) and every command-line option
goes through these checks, so the same value gets the same verdict everywhere: numbers are finite (no NaN, no
infinity, no booleans), ranges are checked, types are exact (``periodic: "no"`` is not a boolean), unknown keys
are refused, and every message names the file (or the option) and the key, in one line (``InputError``).

YAML is parsed with limits: at most ``MAX_YAML_BYTES`` of text and ``MAX_YAML_NODES`` nodes after alias
expansion, so a "billion laughs" document of a few hundred bytes is refused before anything expands it.
"""

from __future__ import annotations

import math
import re

import numpy as np
import yaml

from .angles import wrap_angle
from .errors import InputError

MAX_YAML_BYTES = 4 * 1024 * 1024
MAX_YAML_NODES = 200_000


def _is_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def check_number(value, key, path=None, *, positive=False, nonnegative=False, minimum=None, maximum=None,
                 integer=False, above=None):
    """``value`` as a finite float (or int when ``integer``), else ``InputError`` naming ``path`` and ``key``.

    ``positive``: > 0; ``nonnegative``: >= 0; ``minimum``/``maximum``: inclusive bounds; ``above``: exclusive
    lower bound. A key that starts with ``--`` is an option (the message then names no file).
    """
    if not _is_number(value):
        kind = "a whole number" if integer else "a finite number"
        raise InputError(f"expected {kind}, got {value!r}", path, key)
    if not math.isfinite(value):
        raise InputError(f"expected a finite number, got {value!r}", path, key)
    if integer and value != int(value):
        raise InputError(f"expected a whole number, got {value!r}", path, key)
    if positive and not value > 0:
        raise InputError(f"must be > 0, got {value!r}", path, key)
    if nonnegative and value < 0:
        raise InputError(f"must be >= 0, got {value!r}", path, key)
    if above is not None and not value > above:
        raise InputError(f"must be > {above:g}, got {value!r}", path, key)
    whole = "a whole number " if integer else ""  # a seed or a count: say what kind of number is wanted
    if minimum is not None and value < minimum:
        raise InputError(f"must be {whole}>= {minimum:g}, got {value!r}", path, key)
    if maximum is not None and value > maximum:
        raise InputError(f"must be {whole}<= {maximum:g}, got {value!r}", path, key)
    return int(value) if integer else float(value)


def number_at(data, key, path=None, *, default=None, prefix="", **number_rules):
    """``check_number`` of ``data[key]`` (the message names ``prefix + key``); "missing key" when it is absent
    or null and there is no ``default``."""
    value = data.get(key, default) if isinstance(data, dict) else None
    if value is None and default is None:
        raise InputError("missing key", path, prefix + key)
    return check_number(value, prefix + key, path, **number_rules)


def vector_at(data, key, n, path=None, *, default=None, **number_rules) -> list[float]:
    """``check_vector`` of ``data[key]`` (``n`` numbers, or one repeated); "missing key" when it is absent
    or null and there is no ``default``."""
    value = data.get(key, default)
    if value is None and default is None:
        raise InputError("missing key", path, key)
    return check_vector(value, n, key, path, **number_rules)


def check_pose(value, key, path=None, default_theta: float = 0.0) -> np.ndarray:
    """``[x, y]`` or ``[x, y, theta]`` of finite numbers -> ``(3,)`` float array, theta wrapped to
    ``[-pi, pi)`` (``angles.wrap_angle``; a heading already in range is kept bit for bit)."""

    if not isinstance(value, (list, tuple)) or len(value) not in (2, 3):
        raise InputError(f"expected [x, y] or [x, y, theta], got {value!r}", path, key)
    out = [check_number(item, key, path) for item in value]
    if len(out) == 2:
        out.append(float(default_theta))
    if not -math.pi <= out[2] < math.pi:
        out[2] = float(wrap_angle(out[2]))
    return np.asarray(out, dtype=float)


_NUMBER_TEXT = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def check_number_text(value, key, path=None, **number_rules) -> float:
    """``check_number`` for the keys of a ROS map YAML, read as ROS map_server reads them: yaml-cpp's
    ``as<double>()`` also takes quoted numbers and forms like ``"1e-05"`` that PyYAML leaves as text."""
    if isinstance(value, str) and _NUMBER_TEXT.fullmatch(value.strip()):
        value = value.strip()
    elif not _is_number(value):
        raise InputError(f"expected a number, got {short_repr(value)}", path, key)
    return check_number(float(value), key, path, **number_rules)


def short_repr(value) -> str:
    """``repr(value)``, cut to 60 characters for a one-line message."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_bool(value, key, path=None) -> bool:
    """A YAML boolean (``true``/``false``); strings such as ``"no"`` are refused, not read as true."""
    if not isinstance(value, bool):
        raise InputError(f"expected true or false, got {value!r}", path, key)
    return value


def check_str(value, key, path=None, choices=None) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"expected a non-empty string, got {value!r}", path, key)
    if choices is not None and value not in choices:
        raise InputError(f"unknown value {value!r}; expected one of {list(choices)}", path, key)
    return value


def check_mapping(value, key, path=None, what="a mapping") -> dict:
    if not isinstance(value, dict):
        raise InputError(f"expected {what}, got {type(value).__name__}", path, key)
    return value


def check_keys(data: dict, allowed, path=None, where: str = "") -> None:
    """Refuse keys of ``data`` not in ``allowed`` (a misspelt key is an error, never silently ignored)."""
    unknown = sorted(str(k) for k in data if k not in allowed)
    if unknown:
        prefix = f"{where}." if where else ""
        raise InputError(f"unknown key(s) {unknown} (allowed: {sorted(allowed)})", path, f"{prefix}{unknown[0]}")


def check_vector(value, n, key, path=None, **number_rules) -> list[float]:
    """A list of ``n`` finite numbers (each checked with ``check_number``'s rules); a scalar repeats ``n``
    times."""
    if _is_number(value):
        value = [value] * n
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise InputError(f"expected a list of {n} numbers, got {value!r}", path, key)
    return [check_number(v, f"{key}[{q}]" if key else f"[{q}]", path, **number_rules) for q, v in enumerate(value)]


def parse_numbers(text: str, option: str, n=None, **number_rules) -> list[float]:
    """A comma-separated option such as ``--eta 0.1,0.1`` or ``--target X0,X1,Y0,Y1``: finite numbers only
    (``nan``/``inf`` refused), ``n`` of them when given (an int or a tuple of allowed counts)."""
    parts = [p.strip() for p in str(text).split(",")]
    values = []
    for p in parts:
        try:
            values.append(float(p))
        except ValueError:
            raise InputError(f"expected comma-separated numbers, got {text!r}", key=option) from None
    counts = (n,) if isinstance(n, int) else n
    if counts is not None and len(values) not in counts:
        want = " or ".join(str(c) for c in counts)
        raise InputError(f"expected {want} comma-separated numbers, got {text!r}", key=option)
    return [check_number(v, option, **number_rules) for v in values]


def check_box(values, key, path=None) -> list[float]:
    """A box ``[xmin, xmax, ymin, ymax]`` of finite numbers with ``xmin < xmax`` and ``ymin < ymax``."""
    box = check_vector(values, 4, key, path)
    if not (box[0] < box[1] and box[2] < box[3]):
        raise InputError(f"expected xmin < xmax and ymin < ymax, got {values!r}", path, key)
    return box


# ---------------------------------------------------------------------------------------------------- YAML
def load_yaml_text(text: str, path=None):
    """Parse YAML text with the size and alias-expansion limits of the module docstring (``InputError``)."""

    if len(text) > MAX_YAML_BYTES:
        raise InputError(f"YAML file too large ({len(text)} bytes; at most {MAX_YAML_BYTES})", path)
    loader = yaml.SafeLoader(text)
    try:
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check_expanded_size(node, path)
            return loader.construct_document(node)
        except yaml.YAMLError as exc:
            line = getattr(getattr(exc, "problem_mark", None), "line", None)
            where = f" (line {line + 1})" if line is not None else ""
            raise InputError(f"invalid YAML{where}", path) from None
        except RecursionError:
            raise InputError("invalid YAML (nested too deeply)", path) from None
    finally:
        loader.dispose()


def _check_expanded_size(root, path) -> None:
    """Count the nodes of ``root`` as if every alias were expanded, without expanding anything."""

    sizes: dict = {}
    open_nodes: set = set()
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            children = [c for pair in node.value for c in pair]
        else:
            sizes[id(node)] = 1
            continue
        if children_done:
            open_nodes.discard(id(node))
            sizes[id(node)] = 1 + sum(sizes[id(c)] for c in children)
            if sizes[id(node)] > MAX_YAML_NODES:
                raise InputError(f"YAML document expands to more than {MAX_YAML_NODES} nodes (alias bomb?)", path)
            continue
        if id(node) in open_nodes:
            raise InputError("YAML document refers to itself (recursive alias)", path)
        open_nodes.add(id(node))
        stack.append((node, True))
        for c in children:
            if id(c) in open_nodes:
                raise InputError("YAML document refers to itself (recursive alias)", path)
            if id(c) not in sizes:
                stack.append((c, False))


def finite_float(value, what: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise InputError(f"{what} must be finite, got {value!r}")
    return out
