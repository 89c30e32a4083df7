"""BVH motion files, read and written in one place: `read` (any common skeleton onto the SMPL
tree, any channel order, y-up or z-up, units inferred), `names` (BVH joint names → SMPL joints,
or a user's YAML mapping), `rest` (rest poses that do not stand, LAFAN1) and `write` (a Motion
as BVH, SMPL offsets and Euler channels)."""

from services.formats.bvh.names import NAME_MAP, load_mapping, normalise_name
from services.formats.bvh.read import (
    BvhData,
    BvhJoint,
    bvh_global_rotations,
    bvh_to_motion,
    joint_map,
    parse_bvh,
    read_bvh,
)
from services.formats.bvh.write import MIXAMO_NAMES, UNITS_M, euler_angles, write_bvh

__all__ = ["MIXAMO_NAMES", "NAME_MAP", "UNITS_M", "BvhData", "BvhJoint", "bvh_global_rotations",
           "bvh_to_motion", "euler_angles", "joint_map", "load_mapping", "normalise_name",
           "parse_bvh", "read_bvh", "write_bvh"]
