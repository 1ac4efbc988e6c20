# The design the node holds: every joint's values, assembled.

# Stamp: when this design was accepted (node clock). frame_id: the ground body's frame.
std_msgs/Header header
# Every joint of the mechanism, cut joints included, in the file's order.
JointDesign[] joints
# Norm of the cut-joint constraint residual at this design (model length unit).
float64 residual_norm
# The mechanism's name from its file.
string mechanism
