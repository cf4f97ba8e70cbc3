"""targets.json, the file of ranked safe frontier targets (paper section III-A; README, File formats): its one
reader, validator and writer, used by ``symexp targets``, ``synth --targets``, ``compose --targets`` and the
exploration rounds.

.. code-block:: json

    {"format": "symexp-targets/1", "map_digest": "<hex>", "complete": false,
     "robots": {"R1": [{"rank": 1, "center": [x, y], "T": [[xmin, ymin], [xmax, ymax]], "S": ..., "F": ...,
                        "unknown_cells": 12, "geodesic_m": 1.5}, ...]}}

Boxes are ``[[xmin, ymin], [xmax, ymax]]`` in world metres, best rank first. Files written before the
``format`` field existed have none and read the same; any other ``format`` is refused.
"""

from __future__ import annotations

import json
import sys

from ..config import check_bool, check_box, check_mapping, check_number, check_vector
from ..errors import InputError
from ..fileio import read_json

FORMAT = "symexp-targets/1"
BOXES = ("T", "S", "F")
STDIN = "<stdin>"


def validate(data, path=None) -> dict:
    """``data`` if it is a targets.json document, else ``InputError`` naming ``path`` and the key:
    ``format`` (absent or ``FORMAT``), ``map_digest`` (string), ``complete`` (boolean),
    ``robots``: ``{id: [{"rank": 1.., "T"|"S"|"F": [[xmin, ymin], [xmax, ymax]], ...}, ...]}`` (``T``
    required)."""
    check_mapping(data, None, path, "a targets.json object")
    if data.get("format", FORMAT) != FORMAT:
        raise InputError(f"not a targets.json of format {FORMAT!r} (format {data['format']!r})", path, "format")
    if "map_digest" in data and not isinstance(data["map_digest"], str):
        raise InputError(f"expected a hex string, got {data['map_digest']!r}", path, "map_digest")
    if "complete" in data:
        check_bool(data["complete"], "complete", path)
    robots = check_mapping(data.get("robots"), "robots", path, "a mapping {robot id: [targets]}")
    for rid, entries in robots.items():
        if not isinstance(entries, list):
            raise InputError(f"expected a list of targets, got {type(entries).__name__}", path, f"robots.{rid}")
        for q, entry in enumerate(entries):
            key = f"robots.{rid}[{q}]"
            check_mapping(entry, key, path, "a target mapping {rank, T, S, F, ...}")
            check_number(entry.get("rank"), f"{key}.rank", path, integer=True, minimum=1)
            for name in BOXES:
                if name in entry:
                    _box(entry[name], f"{key}.{name}", path)
                elif name == "T":
                    raise InputError("missing key", path, f"{key}.T")
    return data


def _box(value, key, path) -> tuple[float, float, float, float]:
    """A ``[[xmin, ymin], [xmax, ymax]]`` box as ``(xmin, xmax, ymin, ymax)``."""
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(c, list) for c in value)):
        raise InputError(f"expected [[xmin, ymin], [xmax, ymax]], got {value!r}", path, key)
    (x0, y0), (x1, y1) = (check_vector(c, 2, key, path) for c in value)
    return tuple(check_box([x0, x1, y0, y1], key, path))


def target_box(entry: dict) -> tuple[float, float, float, float]:
    """The ``T`` box of one target entry of a validated document as ``(xmin, xmax, ymin, ymax)``, the
    order ``synthesize`` and the controller files use."""
    return _box(entry["T"], "T", None)


def read(path) -> dict:
    """The validated document of targets.json at ``path``, or of stdin when ``path`` is '-' (read directly,
    so ``symexp targets ... -o - | symexp synth ... --targets -`` needs no temporary file)."""
    if str(path) != "-":
        return validate(read_json(path), path)

    raw = sys.stdin.buffer.read()
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text (expected targets.json)", STDIN) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON (line {exc.lineno})", STDIN) from None
    if not isinstance(data, dict):
        raise InputError("expected a JSON object at the top level", STDIN)
    return validate(data, STDIN)


def check_map(data: dict, map_digest: str | None, path, what: str = "the map given") -> None:
    """``InputError`` unless the document was made for the map of ``map_digest`` (a document without
    ``map_digest``, or no map to compare with, passes)."""
    if map_digest is not None and data.get("map_digest") not in (None, map_digest):
        raise InputError(f"map digest does not match {what} (targets were made for another map)",
                         STDIN if str(path) == "-" else path, "map_digest")


def target_of(data: dict, robot_id: str, rank: int, path=None) -> tuple[float, float, float, float]:
    """The ``T`` box ``(xmin, xmax, ymin, ymax)`` of ``robot_id``'s target of the given ``rank`` in a
    validated document (``path``: where it came from, for the messages)."""
    path = STDIN if str(path) == "-" else path
    robots = data["robots"]
    if robot_id not in robots:
        raise InputError(f"no targets for robot {robot_id!r}", path, "robots")
    entries = robots[robot_id]
    for entry in entries:
        if entry["rank"] == rank:
            return target_box(entry)
    raise InputError(f"robot {robot_id!r} has no target of rank {rank} ({len(entries)} targets)", path, "rank")


def document(result) -> dict:
    """The targets.json document of a ``targets.sftd.SFTDResult``."""
    return {"format": FORMAT, "map_digest": result.map_digest, "complete": result.complete,
            "robots": {i: [t.to_json() for t in result.targets[i]] for i in result.ids}}
