# The outcome of a request on ~/design_change. Fields as in the response of srv/Reassemble.
# Outcomes (status).
uint8 STATUS_CONVERGED=0
uint8 STATUS_NOT_CONVERGED=1
uint8 STATUS_INVALID_REQUEST=2
uint8 STATUS_TIMED_OUT=3
# The solve converged but the state file could not be written: nothing was applied.
uint8 STATUS_STORAGE_ERROR=4

# True when the mechanism assembled (and, unless dry_run, the design was applied).
bool success
# One of the STATUS_ constants.
uint8 status
# What happened, for people (the reason of a refusal, the residual reached, ...).
string message
# Newton steps taken, continuation stages included.
uint32 iterations
# Norm of the cut-joint residual reached (model length unit).
float64 residual_norm
# Joint coordinates of the configuration reached (for a refused request: of the held design).
sensor_msgs/JointState joint_state
# Every joint of the design reached (for a refused request: the held design).
JointDesign[] design
# Per cut joint, its name and the norm of its equations at the configuration reached: where a
# change that does not assemble fails to close.
string[] cut_joints
float64[] cut_residuals
# When the change converged: whether the result is in another assembly mode than the held design
# it started from (no path of small moves that keep the loops closed leads from one to the
# other), and which loops, in words.
bool mode_changed
string mode_note
# When the change did not assemble: the smallest change of the attachment vectors (and, if those
# cannot, the joint frames) the request did not set that makes it assemble, as changes to send
# with it: the request with them was solved before the answer and assembles (empty when the
# change assembled, or when no such change was found).
DesignChange[] nearest_feasible
