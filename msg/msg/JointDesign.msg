# The design values of one joint.

# Joint name, as in the mechanism file.
string name
# fixed, revolute, prismatic, cylindrical, universal or spherical.
string type
# Joint coordinates (radians for angles, the model's length unit for translations); empty for
# cut joints, which have none.
float64[] q
# s'_ij: the joint origin on the parent body, in the parent body frame (model length unit).
geometry_msgs/Vector3 s_parent
# s'_ji: the joint origin on the child body, in the child body frame (model length unit).
geometry_msgs/Vector3 s_child
# C_ij: the parent-side joint frame in the parent body frame.
geometry_msgs/Quaternion frame_parent
# C_ji: the child-side joint frame in the child body frame.
geometry_msgs/Quaternion frame_child
# True for a cut joint (one that closes a loop with constraint equations).
bool cut
