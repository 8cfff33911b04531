"""Poses as [x y z qw qx qy qz] (position, then the unit quaternion scalar first, MuJoCo's
order) and their rotations, through Pinocchio's quaternion."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def rotation_of(palm_T: np.ndarray) -> np.ndarray:
    """R (3, 3) of a pose [x y z qw qx qy qz] (the quaternion normalised)."""
    w, x, y, z = palm_T[3:7]
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """[qw qx qy qz] (4,) of a rotation matrix."""
    x, y, z, w = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()
    return np.array([w, x, y, z])
