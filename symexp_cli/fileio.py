"""Atomic file output and small readers shared by every stage.

Every output of symexp is written to a temporary file in the destination folder and renamed into place, so a
crash, a Ctrl-C or an error never leaves a half-written file behind (README, Conventions).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from . import budget
from .config import MAX_YAML_BYTES, load_yaml_text
from .errors import InputError


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds."""
    path = Path(path)
    _check_folder(path.parent)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path), suffix=suffix or ".tmp")
    os.close(fd)
    # mkstemp makes the file private (0600); outputs get the usual permissions (0666 minus the umask)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync(path.parent)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _check_folder(folder: Path) -> None:
    """``InputError`` when ``folder`` or one of its parents exists and is not a folder."""
    for p in (folder, *folder.parents):
        if p.exists():
            if not p.is_dir():
                raise InputError("exists and is not a folder", p)
            return


def _temporary_prefix(path: Path) -> str:
    """``.NAME.PID.``: a temporary output names the process writing it, so a later run can tell a leftover
    of a killed process (``kill -9`` between write and rename) from a write in progress."""
    return f".{path.name}.{os.getpid()}."


def _remove_stale_temporaries(path: Path) -> None:
    """Remove the temporary outputs for ``path`` left by processes that no longer run."""
    prefix = f".{path.name}."
    with contextlib.suppress(OSError):
        for p in path.parent.iterdir():
            if not (p.name.startswith(prefix) and p.name.endswith(".tmp")):
                continue
            pid = p.name[len(prefix):].split(".", 1)[0]
            if pid.isdigit() and int(pid) != os.getpid() and not _running(int(pid)):
                with contextlib.suppress(OSError):
                    p.unlink()


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def _fsync(path) -> None:
    """Flush a file (or a folder, for the rename) to the disk, where the platform allows."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class OutputSet:
    """The outputs of one command, all or nothing: each is written to a temporary name in its destination
    folder and fsynced; ``commit`` renames them all into place; on any failure (``all_or_nothing``) the
    temporary files, the files already renamed and the folders this set created are removed."""

    def __init__(self):
        self._pending: list = []   # (tmp, final)
        self._stdout: list = []
        self._created: list = []   # finals renamed into place
        self._dirs: list = []      # folders this set created, deepest last

    def mkdir(self, folder) -> Path:
        folder = Path(folder)
        missing = []
        for p in (folder, *folder.parents):
            if p.exists():
                if not p.is_dir():
                    raise InputError("exists and is not a folder", p)
                break
            missing.append(p)
        folder.mkdir(parents=True, exist_ok=True)
        self._dirs.extend(reversed(missing))
        return folder

    def write_bytes(self, path, data: bytes) -> None:
        if str(path) == "-":
            self._stdout.append(data)
            return
        path = Path(path)
        self.mkdir(path.parent)
        _remove_stale_temporaries(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temporary_prefix(path), suffix=".tmp")
        self._pending.append((Path(tmp), path))
        umask = os.umask(0)
        os.umask(umask)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~umask)

    def write_text(self, path, text: str) -> None:
        self.write_bytes(path, text.encode("utf-8"))

    def write_json(self, path, obj) -> None:
        self.write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")

    def commit(self) -> None:
        for tmp, final in self._pending:
            os.replace(tmp, final)
            self._created.append(final)
        for folder in {final.parent for _, final in self._pending}:
            _fsync(folder)
        self._pending = []
        if self._stdout:
            for data in self._stdout:
                sys.stdout.buffer.write(data)
            sys.stdout.flush()

    def discard(self) -> None:
        for tmp, _ in self._pending:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for final in self._created:
            with contextlib.suppress(OSError):
                os.unlink(final)
        for folder in reversed(self._dirs):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty: never what someone else put there
        self._pending, self._created, self._dirs = [], [], []


@contextlib.contextmanager
def all_or_nothing():
    """Yield an ``OutputSet``; commit it when the block succeeds, discard it on any exception."""
    outputs = OutputSet()
    try:
        yield outputs
        outputs.commit()
    except BaseException:
        outputs.discard()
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
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    write_text(path, text)


def write_npz(path, **arrays) -> None:
    """Write an uncompressed-safe ``.npz`` atomically (np.savez_compressed onto a temp file, then rename)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_bytes(path, buf.getvalue())


MAX_TEXT_BYTES = 256 * 1024 * 1024  # JSON and YAML inputs larger than this are refused before reading


def read_text(path, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """A UTF-8 text file of at most ``max_bytes``; a missing, unreadable or larger file is an ``InputError``
    naming it."""
    try:
        size = os.stat(path).st_size
        if size > max_bytes:
            raise InputError(f"file too large ({size} bytes; at most {max_bytes})", path)
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read: {exc}", path) from None


def read_yaml(path) -> dict:
    """Read a YAML mapping; any problem is an ``InputError`` naming the file."""

    path = Path(path)

    data = load_yaml_text(read_text(path, MAX_YAML_BYTES), path)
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
    """Load every array of an ``.npz`` into memory; an unreadable file is an ``InputError``. The arrays'
    declared sizes are checked against the memory budget (``budget``) before any is loaded."""

    path = Path(path)
    headers = npz_headers(path)
    declared = sum(math.prod(shape) * dtype.itemsize for shape, dtype in headers.values())
    budget.check(declared, "loading its arrays", path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile, pickle and format errors all mean the same thing to a user
        raise InputError(f"not a readable .npz file ({type(exc).__name__})", path) from None


def npz_headers(path) -> dict:
    """``{name: (shape, dtype)}`` of the arrays of an ``.npz``, read from their headers without loading any
    (``InputError`` for a file that is not a readable ``.npz`` of plain arrays)."""

    path = Path(path)
    if not path.exists():
        raise InputError("file not found", path)
    out = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for name in zf.namelist():
                with zf.open(name) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read(fh)
                if dtype.hasobject:
                    raise ValueError("object arrays are not allowed")
                if any(int(n) < 0 for n in shape):
                    raise ValueError("negative array shape")
                key = name[:-4] if name.endswith(".npy") else name
                out[key] = (tuple(int(n) for n in shape), dtype)
    except Exception as exc:
        raise InputError(f"not a readable .npz file ({type(exc).__name__})", path) from None
    return out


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
