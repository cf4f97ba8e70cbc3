"""Atomic file output and small readers shared by every stage.

Every output of symexp is written to a temporary file in the destination folder and renamed into place, so a
crash, a Ctrl-C or an error never leaves a half-written file behind (README, Conventions).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import yaml

from .errors import InputError


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix or ".tmp")
    os.close(fd)
    # mkstemp makes the file private (0600); outputs get the usual permissions (0666 minus the umask)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path, text: str) -> None:
    write_bytes(path, text.encode("utf-8"))


def write_json(path, obj) -> None:
    """Write JSON atomically; ``path == '-'`` writes to stdout."""
    text = json.dumps(obj, indent=2, sort_keys=False) + "\n"
    if str(path) == "-":
        import sys

        sys.stdout.write(text)
        sys.stdout.flush()
        return
    write_text(path, text)


def write_npz(path, **arrays) -> None:
    """Write an uncompressed-safe ``.npz`` atomically (np.savez_compressed onto a temp file, then rename)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_bytes(path, buf.getvalue())


def read_text(path) -> str:
    """A UTF-8 text file; a missing or unreadable file is an ``InputError`` naming it."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read: {exc}", path) from None


def read_yaml(path) -> dict:
    """Read a YAML mapping; any problem is an ``InputError`` naming the file."""
    path = Path(path)
    text = read_text(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        where = f" (line {line + 1})" if line is not None else ""
        raise InputError(f"invalid YAML{where}", path) from None
    if not isinstance(data, dict):
        raise InputError("expected a YAML mapping at the top level", path)
    return data


def read_json(path) -> dict:
    path = Path(path)
    text = read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON (line {exc.lineno})", path) from None
    if not isinstance(data, dict):
        raise InputError("expected a JSON object at the top level", path)
    return data


def read_npz(path) -> dict:
    """Load every array of an ``.npz`` into memory; an unreadable file is an ``InputError``."""
    path = Path(path)
    if not path.exists():
        raise InputError("file not found", path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile, pickle and format errors all mean the same thing to a user
        raise InputError(f"not a readable .npz file ({type(exc).__name__})", path) from None


def bundled(relative: str) -> Path:
    """Path of a file shipped with symexp (``configs/...`` or ``maps/...``), from a checkout or an install.

    A checkout (or editable install) has them beside the package; a wheel ships them as ``symexp_cli/bundled``.
    """
    here = Path(__file__).resolve().parent
    for root in (here.parent, here / "bundled"):
        candidate = root / relative
        if candidate.exists():
            return candidate
    return here.parent / relative
