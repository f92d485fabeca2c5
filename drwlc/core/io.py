"""Files: atomic writes, image reading with clear errors, parameter loading.

Every output is written to a temporary path beside its destination and renamed into
place, so a failed run never leaves a half-written file or destroys an earlier one.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np
import yaml

from drwlc.core.errors import InputError


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def write_json(path: str | os.PathLike, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=1))


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> None:
    """A matplotlib figure written to `path` as a PNG, atomically, and closed."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike):
    """Yield a temporary folder that replaces `path` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = path.with_name(f".{path.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    if path.exists():
        os.replace(path, old)
    os.replace(tmp, path)
    shutil.rmtree(old, ignore_errors=True)


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff")


def list_images(folder: str | os.PathLike, what: str = "folder") -> list[Path]:
    """The image files under `folder` (any depth, sorted); InputError if it is missing or has none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: {what} not found")
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"{folder}: {what} has no images ({', '.join(IMAGE_SUFFIXES)})")
    return files


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write an RGB (H, W, 3) or gray (H, W) uint8 image as PNG."""
    img = rgb[..., ::-1] if rgb.ndim == 3 else rgb
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img))
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, buf.tobytes())


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an image as RGB uint8 (H, W, 3); InputError if missing or unreadable.
    An alpha channel is composited on the white backdrop."""
    rgb, alpha = read_rgba(path)
    if alpha is not None:
        rgb = _composite_on_white(rgb, alpha)
    return rgb


def read_rgba(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """Read an image as RGB uint8 (H, W, 3) and its alpha channel uint8 (H, W), None when it
    has none; InputError if missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: image not found")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise InputError(f"{path}: not a readable image")
    if img.dtype != np.uint8:
        img = (img / (65535.0 if img.dtype == np.uint16 else img.max() or 1) * 255).astype(np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB), None
    if img.shape[2] == 4:
        return np.ascontiguousarray(img[..., 2::-1]), np.ascontiguousarray(img[..., 3])
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB), None


def _composite_on_white(rgb: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    # A NeRF-synthetic RGBA image has a transparent backdrop; the rig's backdrop is white.
    a = alpha[..., None].astype(np.float32) / 255.0
    return np.clip(rgb.astype(np.float32) * a + 255.0 * (1 - a), 0, 255).round().astype(np.uint8)


def read_gray(path: str | os.PathLike, what: str = "mask") -> np.ndarray:
    """Read an image as gray uint8 (H, W) (a soft mask: 255 the object); InputError naming it."""
    path = Path(path)
    data = np.fromfile(str(path), dtype=np.uint8) if path.is_file() else np.zeros(0, np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise InputError(f"{path}: {what} not found or unreadable")
    return img


def read_mask(path: str | os.PathLike) -> np.ndarray:
    """Read a binary mask PNG as bool (H, W)."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(f"{path}: mask not found or unreadable")
    return img > 127


def read_json(path: str | os.PathLike, what: str = "file", hint: str = ""):
    """The parsed JSON of `path`; InputError naming it when it is missing (with `hint`, e.g.
    "run the watch stage") or does not parse."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {what} not found" + (f" ({hint})" if hint else ""))
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: does not parse as JSON ({e})") from None


def load_params(path: str | os.PathLike = "params.yaml") -> dict:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: parameters file not found")
    try:
        params = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise InputError(f"{path}: does not parse as YAML ({e})") from None
    if not isinstance(params, dict):
        raise InputError(f"{path}: expected a mapping of stage sections")
    return params
