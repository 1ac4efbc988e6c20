# One design change: set one parameter of the mechanism to a new value.

# The parameter, JOINT.FIELD: FIELD is q (joint coordinates), s_parent or s_child (joint
# attachment vectors s'_ij, s'_ji), frame_parent or frame_child (joint frames C_ij, C_ji).
# Examples: "S23.s_parent", "R43.frame_parent", "R41.q".
string parameter

# The new value. q: one entry per coordinate (radians for angles, the model's length unit for
# translations). s_parent, s_child: 3 entries, the model's length unit, in the body frame.
# frame_parent, frame_child: 4 Euler parameters [e0, e1, e2, e3] (a unit quaternion [w, x, y, z];
# near-unit ones are normalised) or 9 entries of the rotation matrix, row by row (near-rotations
# are projected, others refused).
float64[] value
