"""The two joint file formats side by side, for the commands that take either: ``symexp-joint/1`` (the
paper's composition, ``joint``) and ``symexp-joint/2`` (reservations, ``plans``). ``read_joint`` validates a
file's ids and every robot's grid and stored configuration before anything uses it, and returns the loaded
file with its independent verifier (``verify_joint`` or ``verify_plans``)."""

from __future__ import annotations

import contextlib
import json

from .errors import InputError


def is_joint(data: dict) -> bool:
    """Whether the arrays of a ``.npz`` are a joint controller file (either format)."""
    from .joint import FORMAT as JOINT_FORMAT
    from .plans import FORMAT as PLANS_FORMAT

    return str(data.get("format", "")) in (PLANS_FORMAT, JOINT_FORMAT)


def read_joint(data: dict, path):
    """``(joint file object, its verifier)`` for the arrays ``data`` of the joint file at ``path``; every
    problem is an ``InputError`` naming the file."""
    from .plans import FORMAT as PLANS_FORMAT

    _validate(data, path)
    if str(data["format"]) == PLANS_FORMAT:
        from .plans import JointPlans as Loader
        from .verify_plans import verify_plans as check
    else:
        from .joint import JointController as Loader
        from .verify_joint import verify_joint as check
    try:
        return Loader(data), check
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise InputError(f"joint controller file is missing or has a bad field: {exc}", path) from None


def _validate(data: dict, path) -> None:
    """Before a joint controller file is used: its ids, and every robot's grid and configuration."""
    from .controller import validate_grid
    from .models import robot_config_from_dict

    ids = data.get("ids")
    if ids is None or ids.ndim != 1 or ids.dtype.kind not in "US" or len(ids) < 1:
        raise InputError("expected a list of robot ids", path, "ids")
    for q in range(len(ids)):
        try:
            validate_grid(data, None, f"r{q}_")
            model = json.loads(str(data[f"r{q}_model"]))
        except (KeyError, ValueError) as exc:
            raise InputError(f"bad joint controller file: {exc}", path) from None
        if not isinstance(model, dict):
            raise InputError("expected the JSON object of a robot configuration", path, f"r{q}_model")
        robot_config_from_dict(model, f"{path}: r{q}_model")


@contextlib.contextmanager
def naming(path):
    """An ``InputError`` raised about a file's contents without naming the file (the robot configuration
    stored in a joint controller) names ``path``."""
    try:
        yield
    except InputError as exc:
        if exc.path is None:
            raise InputError(str(exc), path) from None
        raise
