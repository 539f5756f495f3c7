"""Every MuJoCo name of the built-in neck72 model, and the muscle order.

Ids are resolved once from these names (`neckhead.biomech.model`); nothing else spells a MuJoCo name.
The muscle order is the order of the 72 activations everywhere: datasets, networks, the API.
"""

from typing import Final

MODEL_NAME: Final = "neck72"

BASE_BODY: Final = "thorax"
HEAD_BODY: Final = "skull"
HEAD_IMU_SITE: Final = "skull_imu"
"""Site at the skull's origin, aligned with the skull's frame: where the head senses its own rotation."""
HEAD_GYRO: Final = "skull_gyro"
"""Gyro on HEAD_IMU_SITE: the head's angular velocity in the skull frame (the semicircular canals), read by the VOR."""
VERTEBRAE: Final = ("c7", "c6", "c5", "c4", "c3", "c2", "c1")
"""Cervical vertebrae from the bottom (on the thorax) to the top (under the skull)."""

LEVELS: Final = ("c7_t1", "c6_c7", "c5_c6", "c4_c5", "c3_c4", "c2_c3", "c1_c2", "c0_c1")
"""The 8 ball joints from the bottom up; level `cX_cY` moves vertebra X on Y (c0 = skull, t1 = thorax)."""

LEVEL_CHILD_BODY: Final = dict(zip(LEVELS, (*VERTEBRAE, HEAD_BODY), strict=True))

EYES: Final = ("eye_l", "eye_r")
EYE_JOINTS: Final = ("eye_l_yaw", "eye_l_pitch", "eye_r_yaw", "eye_r_pitch")
"""Eye joints (hinges): yaw about the skull's z axis (positive = left), pitch about -y (positive = up)."""
EYE_ACTUATORS: Final = EYE_JOINTS

BASE_JOINTS: Final = ("base_x", "base_y", "base_z", "base_pitch", "base_roll")
"""Joints that drive the shoulder base in the simulated (driven-base) variant of every model, in kinematic order:
slides along world x, y, z, then a hinge about world y (pitch, top forward) and one about the pitched x (roll, left
up), so the base's orientation is R_y(pitch) · R_x(roll) as in `neckhead.biomech.frames`."""
BASE_IMU_SITE: Final = "base_imu"
"""Site at the base's pivot, aligned with its anatomical frame (x forward, z up): where the body senses motion."""
BASE_ACCELEROMETER: Final = "base_accelerometer"
"""Accelerometer on BASE_IMU_SITE: the specific force (acceleration minus gravity) the vestibular system senses."""

LAYERS: Final = ("superficial", "intermediate", "deep")
LAYER_COUNTS: Final = {"superficial": 12, "intermediate": 12, "deep": 48}

MUSCLES: tuple[str, ...] = (
    "sternocleidomastoid_sternal_r",
    "sternocleidomastoid_sternal_l",
    "sternocleidomastoid_clavicular_r",
    "sternocleidomastoid_clavicular_l",
    "trapezius_descending_r",
    "trapezius_descending_l",
    "trapezius_c7_acromial_r",
    "trapezius_c7_acromial_l",
    "splenius_capitis_r",
    "splenius_capitis_l",
    "levator_scapulae_r",
    "levator_scapulae_l",
    "semispinalis_capitis_r",
    "semispinalis_capitis_l",
    "splenius_cervicis_r",
    "splenius_cervicis_l",
    "longissimus_capitis_r",
    "longissimus_capitis_l",
    "scalenus_anterior_r",
    "scalenus_anterior_l",
    "scalenus_medius_r",
    "scalenus_medius_l",
    "longus_capitis_r",
    "longus_capitis_l",
    "rectus_capitis_anterior_r",
    "rectus_capitis_anterior_l",
    "rectus_capitis_posterior_minor_r",
    "rectus_capitis_posterior_minor_l",
    "obliquus_capitis_superior_r",
    "obliquus_capitis_superior_l",
    "longus_colli_c1_c2_r",
    "longus_colli_c1_c2_l",
    "rectus_capitis_posterior_major_r",
    "rectus_capitis_posterior_major_l",
    "obliquus_capitis_inferior_r",
    "obliquus_capitis_inferior_l",
    "longus_colli_c2_c3_r",
    "longus_colli_c2_c3_l",
    "multifidus_c2_c3_r",
    "multifidus_c2_c3_l",
    "rotator_brevis_c2_c3_r",
    "rotator_brevis_c2_c3_l",
    "longus_colli_c3_c4_r",
    "longus_colli_c3_c4_l",
    "multifidus_c3_c4_r",
    "multifidus_c3_c4_l",
    "rotator_brevis_c3_c4_r",
    "rotator_brevis_c3_c4_l",
    "longus_colli_c4_c5_r",
    "longus_colli_c4_c5_l",
    "multifidus_c4_c5_r",
    "multifidus_c4_c5_l",
    "rotator_brevis_c4_c5_r",
    "rotator_brevis_c4_c5_l",
    "longus_colli_c5_c6_r",
    "longus_colli_c5_c6_l",
    "multifidus_c5_c6_r",
    "multifidus_c5_c6_l",
    "rotator_brevis_c5_c6_r",
    "rotator_brevis_c5_c6_l",
    "longus_colli_c6_c7_r",
    "longus_colli_c6_c7_l",
    "multifidus_c6_c7_r",
    "multifidus_c6_c7_l",
    "rotator_brevis_c6_c7_r",
    "rotator_brevis_c6_c7_l",
    "longus_colli_c7_t1_r",
    "longus_colli_c7_t1_l",
    "multifidus_c7_t1_r",
    "multifidus_c7_t1_l",
    "rotator_brevis_c7_t1_r",
    "rotator_brevis_c7_t1_l",
)
"""The 72 muscle actuators (and their tendons `<name>_tendon`), right then left for each table row."""


def tendon_name(muscle: str) -> str:
    """The spatial tendon that carries a muscle's path."""
    return f"{muscle}_tendon"


def site_name(muscle: str, point: str) -> str:
    """Path-point site of a muscle: point is 'origin', 'insertion' or 'via<k>'."""
    return f"{muscle}_{point}"
