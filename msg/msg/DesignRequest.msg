# A design change request without a reply (topic ~/design_change); the outcome is published
# on ~/result. Fields as in srv/Reassemble.
# Design changes to apply together. Empty: re-assemble the held design as it is.
DesignChange[] changes
# Free unknowns: groups "q" (all joint coordinates), "s" (s_parent of every joint, s_child of cut
# joints), "p" (frame_parent of every joint, frame_child of cut joints), and parameter names
# JOINT.FIELD. A parameter set by this request is held fixed unless named here. Empty: ["q"].
string[] free
# Residual norm counted as assembled (model length unit), in (0, 1]; 0: the node default
# (parameter solver.tolerance).
float64 tolerance
# Newton steps allowed in all, at most 100000; 0: the node default (parameter
# solver.max_iterations).
uint32 max_iterations
# Solve and answer, but do not change the held design or publish it.
bool dry_run
# Wall-clock limit of the solve, seconds, in (0, 3600]; 0: the node default (parameter
# solver.timeout). Can only lower the node default.
float64 timeout
# Assembly mode to solve in: 0, the held design's (and when the change is out of its reach,
# the nearest mode of the new design that closes); K >= 1, mode K of the held design as
# reassembly modes numbers them (nearest first), kept: no other mode is tried.
uint32 mode
