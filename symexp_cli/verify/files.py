"""The two joint file formats side by side, for the commands that take either: ``symexp-joint/1`` (the
paper's composition, ``formats.joint_file``) and ``symexp-joint/2`` (reservations, ``formats.plan_file``). ``read_joint`` validates a
file's ids and every robot's grid and stored configuration before anything uses it, and returns the loaded
file with its independent verifier (``verify.joint`` or ``verify.plans``)."""

from __future__ import annotations

import contextlib
import json

from ..errors import InputError
from ..formats.controller_file import validate_grid
from ..formats.joint_file import FORMAT as JOINT_FORMAT
from ..formats.joint_file import JointController
from ..formats.plan_file import FORMAT as PLANS_FORMAT
from ..formats.plan_file import JointPlans
from ..robots.robot import robot_config_from_dict
from .joint import verify_joint
from .plans import verify_plans


def is_joint(data: dict) -> bool:
    """Whether the arrays of a ``.npz`` are a joint controller file (either format)."""

    return str(data.get("format", "")) in (PLANS_FORMAT, JOINT_FORMAT)


def read_joint(data: dict, path):
    """``(joint file object, its verifier)`` for the arrays ``data`` of the joint file at ``path``; every
    problem is an ``InputError`` naming the file."""

    _validate(data, path)
    if str(data["format"]) == PLANS_FORMAT:
        loader, check = JointPlans, verify_plans
    else:
        loader, check = JointController, verify_joint
    try:
        return loader(data), check
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise InputError(f"joint controller file is missing or has a bad field: {exc}", path) from None


def _validate(data: dict, path) -> None:
    """Before a joint controller file is used: its ids, and every robot's grid and configuration."""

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
