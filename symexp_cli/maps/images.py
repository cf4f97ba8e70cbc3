"""Map images: PGM and PNG decoded to grey values as ROS's map loaders see them (``maps/FORMAT.md``).

PGM P2 and P5, 8 and 16 bit, are parsed here: OpenCV ignores a PGM's maxval and gives ``None`` for a
truncated file. PNG goes through OpenCV. Headers are read first, so an image is refused against the memory
budget (``budget``) before it is decoded, and a PGM is read only as far as its declared raster."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from .. import budget
from ..errors import InputError

_PNM_WS = b" \t\n\r\v\f"
_PNM_KINDS = {b"P2": (1, False), b"P3": (3, False), b"P5": (1, True), b"P6": (3, True)}


def parse_pnm(data: bytes, path=None) -> tuple[np.ndarray, int]:
    """Decode a PGM (P2 plain, P5 raw) or PPM (P3, P6) image held in ``data``.

    Returns ``(pixels, maxval)``: ``pixels`` is ``uint8`` (maxval < 256) or ``uint16`` of shape ``(h, w)``
    (PGM) or ``(h, w, 3)`` (PPM, RGB order), top image row first. Netpbm rules: comments (``#`` to the end
    of the line) anywhere in the header, any whitespace between header fields, exactly one whitespace
    character after maxval, 16-bit samples big-endian. Trailing bytes after the raster are ignored (netpbm
    allows several images per file; ROS reads the first). Every defect is an ``InputError`` naming ``path``:
    a truncated raster, a sample above maxval, maxval outside 1..65535, a malformed header.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise InputError("image data must be bytes", path)
    data = bytes(data)
    kind = data[:2]
    if kind not in _PNM_KINDS:
        raise InputError(f"not a PGM/PPM image (magic {kind!r})", path)
    channels, binary = _PNM_KINDS[kind]
    n = len(data)
    pos = 2
    if pos < n and data[pos] not in _PNM_WS and data[pos] != 0x23:
        raise InputError("bad PNM header: no whitespace after the magic number", path)

    def skip(pos: int) -> int:
        while pos < n:
            ch = data[pos]
            if ch in _PNM_WS:
                pos += 1
            elif ch == 0x23:  # '#': comment to the end of the line
                while pos < n and data[pos] not in b"\n\r":
                    pos += 1
            else:
                break
        return pos

    fields = []
    for name in ("width", "height", "maxval"):
        pos = skip(pos)
        start = pos
        while pos < n and 0x30 <= data[pos] <= 0x39:
            pos += 1
        if pos == start:
            if pos >= n:
                raise InputError(f"truncated image header (no {name})", path)
            raise InputError(f"bad PNM header: {name} is not a number", path)
        if pos - start > 12:
            raise InputError(f"bad PNM header: {name} too large", path)
        fields.append(int(data[start:pos]))
        if pos < n and data[pos] not in _PNM_WS and data[pos] != 0x23:
            raise InputError(f"bad PNM header: unexpected byte after {name}", path)
    width, height, maxval = fields
    if width < 1 or height < 1:
        raise InputError(f"image has no pixels ({width} x {height})", path)
    if not 1 <= maxval <= 65535:
        raise InputError(f"maxval {maxval} outside 1..65535", path)
    # Exactly one whitespace character ends the header; a comment right after maxval ends with its newline.
    if pos >= n:
        raise InputError("truncated image (no pixel data)", path)
    if data[pos] == 0x23:
        while pos < n and data[pos] not in b"\n\r":
            pos += 1
    pos += 1
    count = width * height * channels
    dtype = np.uint8 if maxval < 256 else np.uint16
    if binary:
        sample_bytes = 1 if maxval < 256 else 2
        need = count * sample_bytes
        have = n - pos
        if have < need:
            raise InputError(f"truncated image: {have} bytes of pixel data, {width}x{height} needs {need}", path)
        raw = np.frombuffer(data, dtype=np.uint8 if sample_bytes == 1 else ">u2", count=count, offset=pos)
        pixels = raw.astype(dtype)
    else:
        body = re.sub(rb"#[^\n\r]*", b" ", data[pos:])
        if count > (len(body) + 1) // 2:  # every sample takes a digit and a separator
            tokens = body.split()
        else:
            tokens = body.split(None, count)[:count]
        if len(tokens) < count:
            raise InputError(f"truncated image: {len(tokens)} samples, {width}x{height} needs {count}", path)
        for token in tokens:
            if not token.isdigit():
                raise InputError(f"non-numeric sample {token[:20]!r} in plain PNM raster", path)
            if len(token.lstrip(b"0")) > 5:
                raise InputError(f"sample value {token[:20].decode()} exceeds maxval {maxval}", path)
        pixels = np.array([int(t) for t in tokens], dtype=np.int64)
    top = int(pixels.max())
    if top > maxval:
        raise InputError(f"sample value {top} exceeds maxval {maxval}", path)
    pixels = pixels.astype(dtype)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape), maxval


def read_image(path) -> tuple[np.ndarray, int, bool]:
    """Read a map image: ``(pixels, maxval, has_alpha)``.

    ``pixels`` has shape ``(h, w)`` (grey) or ``(h, w, C)`` with colour channels in RGB order and alpha last
    (``C`` = 3 or 4), top image row first. PNM (P2/P3/P5/P6, recognised by its magic number, whatever the
    file name) is parsed here so maxval is honoured; other formats (PNG 1..16-bit grey/RGB/RGBA/palette,
    BMP, ...) are decoded by OpenCV with ``IMREAD_UNCHANGED``: palette images arrive expanded to colour and
    grey+alpha as four channels, as SDL_image hands them to ROS1. ``maxval`` is 255 or 65535 for those.
    """
    head = _read_bytes(path, _IMAGE_HEAD_BYTES)
    declared = _declared_image(head)
    limit = None
    if declared is not None:
        cols, rows, channels, sample_bytes = declared
        budget.check(budget.estimate_image(rows, cols, channels, sample_bytes),
                     f"decoding a {cols} x {rows} image", path)
        if head[:2] in (b"P5", b"P6"):  # read the raster it declares, never what may trail it
            limit = _IMAGE_HEAD_BYTES + rows * cols * channels * sample_bytes
        elif head[:2] in (b"P2", b"P3"):  # a plain sample takes at most a few bytes (leading zeros aside)
            limit = _IMAGE_HEAD_BYTES + rows * cols * channels * 32
    data = _read_bytes(path, limit)
    if data[:2] in _PNM_KINDS:
        pixels, maxval = parse_pnm(data, path)
        return pixels, maxval, False
    return _decode_with_opencv(data, path)


_IMAGE_HEAD_BYTES = 1 << 16
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}


def _declared_image(head: bytes):
    """``(width, height, channels, bytes per sample)`` an image header declares (PNM or PNG), else None."""
    if head[:2] in _PNM_KINDS:
        tokens = re.sub(rb"#[^\n\r]*", b" ", head[2:4096]).split()[:3]
        if len(tokens) == 3 and all(t.isdigit() and len(t) <= 12 for t in tokens):
            w, h, maxval = (int(t) for t in tokens)
            return w, h, _PNM_KINDS[head[:2]][0], 1 if maxval < 256 else 2
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and len(head) >= 26:
        w, h = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
        return w, h, _PNG_CHANNELS.get(head[25], 4), 2 if head[24] == 16 else 1
    return None


def _read_bytes(path, limit: int | None = None) -> bytes:
    """The file's bytes, at most ``limit`` of them."""
    path = Path(path)
    try:
        if limit is not None:
            with open(path, "rb") as fh:
                return fh.read(limit)
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError("image file not found", path) from None
    except IsADirectoryError:
        raise InputError("image path is a directory", path) from None
    except OSError as exc:
        raise InputError(f"cannot read image: {exc.strerror or exc}", path) from None
    except ValueError:  # e.g. an embedded NUL byte in the name
        raise InputError("invalid image file name", path) from None


def _decode_with_opencv(data: bytes, path) -> tuple[np.ndarray, int, bool]:
    if not data:
        raise InputError("empty image file", path)
    previous = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # our one-line error is enough
    try:
        img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        img = None
    finally:
        cv2.utils.logging.setLogLevel(previous)
    if img is None or img.size == 0:
        raise InputError("cannot decode image (unsupported format, truncated or corrupt file)", path)
    if img.dtype == np.uint8:
        maxval = 255
    elif img.dtype == np.uint16:
        maxval = 65535
    else:
        raise InputError(f"unsupported pixel type {img.dtype} (expected 8 or 16 bit)", path)
    if img.ndim == 2:
        return img, maxval, False
    channels = img.shape[2]
    if channels == 1:
        return img[:, :, 0], maxval, False
    if channels == 2:  # grey + alpha (TIFF and friends): expand like SDL_image does
        g, a = img[:, :, 0], img[:, :, 1]
        return np.stack([g, g, g, a], axis=-1), maxval, True
    if channels == 3:
        return np.ascontiguousarray(img[:, :, ::-1]), maxval, False
    if channels == 4:
        return np.ascontiguousarray(img[:, :, [2, 1, 0, 3]]), maxval, True
    raise InputError(f"unsupported image with {channels} channels", path)
