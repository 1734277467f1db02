"""Fixed facts of the Mini Cheetah layout: leg order, joint naming, signs, and array sizes.

Everything that indexes a leg or a joint goes through the names defined here, once.
Numbers that a user may want to tune (masses, gains, noise) live in the YAML configs instead.
"""

from __future__ import annotations

import numpy as np

# Leg order as on the Mini Cheetah: 0 = front right, 1 = front left, 2 = hind right, 3 = hind left.
LEG_NAMES: tuple[str, ...] = ("FR", "FL", "HR", "HL")
NUM_LEGS = 4
JOINT_KINDS: tuple[str, ...] = ("abad", "hip", "knee")
JOINTS_PER_LEG = 3
NUM_JOINTS = NUM_LEGS * JOINTS_PER_LEG

# +1 for a left leg, -1 for a right leg (y axis points left).
SIDE_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])
# +1 for a front leg, -1 for a hind leg.
FRONT_SIGN = np.array([1.0, 1.0, -1.0, -1.0])

GRAVITY_MPS2 = 9.81


def joint_name(leg: int, kind: str) -> str:
    """MJCF joint name of one joint, for example ``FR_hip``."""
    return f"{LEG_NAMES[leg]}_{kind}"


def joint_names() -> list[str]:
    """All twelve joint names in controller order (leg-major, abad/hip/knee)."""
    return [joint_name(leg, kind) for leg in range(NUM_LEGS) for kind in JOINT_KINDS]


def foot_name(leg: int) -> str:
    """MJCF geom and site name of one foot."""
    return f"{LEG_NAMES[leg]}_foot"
