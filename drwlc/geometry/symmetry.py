"""An object's declared symmetry about its up axis (``capture.symmetry``) and errors modulo it.

A symmetry is null (none), an integer n (n-fold: the object looks the same turned by
360 / n degrees about z) or ``"continuous"`` (a body of revolution).
"""

from __future__ import annotations

import numpy as np

from drwlc.core.errors import InputError
from drwlc.geometry.pose6d import rotation_about, rotation_error_deg
from drwlc.geometry.viewpoint import angle_error, array_module

# capture.symmetry's value for an object that looks the same from every azimuth (a bottle).
CONTINUOUS = "continuous"


def symmetry_period(symmetry) -> float | None:
    """The azimuth period in degrees of a declared symmetry about the object's up axis (z):
    360 / n for n-fold, 0 for ``"continuous"``, None for none (null or 1)."""
    if symmetry is None or symmetry == 1:
        return None
    if symmetry == CONTINUOUS:
        return 0.0
    return 360.0 / int(symmetry)


def check_symmetry(symmetry, where: str) -> None:
    """InputError unless `symmetry` is null, an integer n >= 1 (n-fold) or "continuous"."""
    if symmetry is None or symmetry == CONTINUOUS:
        return
    if isinstance(symmetry, bool) or not isinstance(symmetry, int) or not 1 <= symmetry <= 360:
        raise InputError(f"{where}={symmetry!r} must be null, an integer n in [1, 360] (n-fold symmetry "
                         f"about the object's up axis) or {CONTINUOUS}")


def symmetric_theta_error(pred, true, symmetry):
    """Azimuth error in degrees modulo the object's symmetry (`symmetry_period`): the least
    wrap-aware error over the turns about z that leave the object unchanged; plain
    `angle_error` without a symmetry, 0 for a continuous one."""
    period = symmetry_period(symmetry)
    if period is None:
        return angle_error(pred, true)
    lib = array_module(pred)
    if period == 0.0:
        return lib.zeros_like(lib.abs(pred - true))
    d = lib.remainder(lib.abs(pred - true), period)
    return lib.minimum(d, period - d)


def symmetric_rotation_error_deg(r_pred, r_true, symmetry) -> np.ndarray:
    """Geodesic angle (degrees) between rotations (..., 3, 3) modulo the object's symmetry about
    its z axis (`symmetry_period`): the least error over the object's turns that leave it
    unchanged, R_true Rz(k period); for a continuous symmetry the angle between the two poses'
    z axes (the least over every turn about z). Plain `rotation_error_deg` without a symmetry."""
    period = symmetry_period(symmetry)
    r_pred, r_true = np.asarray(r_pred, dtype=np.float64), np.asarray(r_true, dtype=np.float64)
    if period is None:
        return rotation_error_deg(r_pred, r_true)
    if period == 0.0:
        cos = (r_pred[..., :, 2] * r_true[..., :, 2]).sum(-1)
        return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    turns = [rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(k * period)) for k in range(int(round(360 / period)))]
    return np.min([rotation_error_deg(r_pred, r_true @ turn) for turn in turns], axis=0)
