# The planner's answer to a target: what to send, what it predicts, and how good it is.
uint8 OK=0                      # predicted error within the configured tolerance
uint8 APPROXIMATE=1             # best reachable plan; error reported honestly
uint8 UNREACHABLE=2             # target outside the workspace; closest plan reported
uint8 INVALID=3                 # bad target (NaN, zero vector, wrong frame, unknown mode): nothing is sent

std_msgs/Header header          # stamp: when the plan was made; frame_id: the base frame
uint8 status
ValveCommand command            # the command that executes the plan (empty when INVALID)
geometry_msgs/Pose predicted_tip  # m, predicted tip pose in the base frame
geometry_msgs/Pose[] predicted_chain_tips  # m, every chain's predicted tip (gripper fingers)
float64 position_error          # m, distance from predicted tip to the target position (0 if none)
float64 position_error_std      # m, the predicted tip's standard deviation (root of its covariance's trace) from
                                # a calibrated scene's parameter covariance, first order (0: the scene has none)
float64 orientation_error       # rad, angle between predicted and target tip orientation/direction
float64 target_error            # in the target's own unit: N/m (stiffness), 1/m (curvature); 0 otherwise
float64 solve_time              # s, wall time spent in the solver
uint32 candidates               # number of candidates evaluated
string message                  # human-readable summary or the reason for INVALID
string segment_model            # kinematic | equilibrium: the segment model the plan was made with
float64 slip_usage              # 1, largest fiber tension / slip tension of the plan (equilibrium model; 0: not checked)
uint32 targets_dropped          # targets (topics) replaced by a newer one before planning, since start-up
PlanStep[] steps                # jam-timing plans: the steps in order, the last one is command (empty: a static plan)
float64 static_error            # rad, the best static plan's direction error when steps are given (0 otherwise)
