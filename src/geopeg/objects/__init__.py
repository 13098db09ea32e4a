"""geopeg.objects: the nine peg/hole pairs as exact profiles, meshes, convex pieces and URDFs.

See docs/DESIGN.md ("objects") for the body frame and the insertion transform.
"""

from geopeg.objects.bodies import (
    INSERTED_PEG_IN_HOLE,
    MIN_WALL,
    ObjectSpec,
    face_square,
    hole_convex_pieces,
    hole_mesh,
    hole_parts,
    hole_slab_pieces,
    max_clearance,
    peg_convex_pieces,
    peg_mesh,
    peg_parts,
    peg_profile_pieces,
    pocket_profile,
    symmetric_inserts,
)
from geopeg.objects.decompose import convex_decompose
from geopeg.objects.export import (
    PLA_DENSITY,
    base_pose_from_body,
    body_from_base_pose,
    body_inertial,
    export_body_urdf,
    export_pair,
    load_body,
    pair_dir,
)
from geopeg.objects.shapes import SHAPES, Shape, all_shapes, make_shape, symmetry_order

__all__ = [
    "INSERTED_PEG_IN_HOLE",
    "MIN_WALL",
    "PLA_DENSITY",
    "SHAPES",
    "ObjectSpec",
    "Shape",
    "all_shapes",
    "base_pose_from_body",
    "body_from_base_pose",
    "body_inertial",
    "convex_decompose",
    "export_body_urdf",
    "export_pair",
    "face_square",
    "hole_convex_pieces",
    "hole_mesh",
    "hole_parts",
    "hole_slab_pieces",
    "load_body",
    "make_shape",
    "max_clearance",
    "pair_dir",
    "peg_convex_pieces",
    "peg_mesh",
    "peg_parts",
    "peg_profile_pieces",
    "pocket_profile",
    "symmetric_inserts",
    "symmetry_order",
]
