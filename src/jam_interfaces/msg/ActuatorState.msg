# Predicted state of every chain of the scene, from the measured valve state.
std_msgs/Header header          # frame_id: the base frame; stamp: of the ValveState used
string segment_model            # kinematic (the paper's rule) | equilibrium (finite fiber stiffness)
SegmentState[] segments         # every segment of the scene, in chain order
geometry_msgs/Pose tip          # tip of the (first) chain in the base frame, m
geometry_msgs/Pose[] chain_tips # tip of every chain (gripper: every fingertip), m

# Lock lengths: a fiber jammed mid-inflation locks at its length then (docs/model.md, "Lock lengths").
uint8 LOCKS_REST=0              # every jammed fiber locked at its rest length (the paper's rule)
uint8 LOCKS_TRACKED=1           # each fiber locked at its length when it jammed, from the valve_state history
uint8 lock_lengths              # LOCKS_*: how the lock stretches below were found (the model's lock_lengths)
string[] fiber_names            # every fiber of the chains' segments, "<segment>/f<j>", in chain order
float64[] fiber_lock_stretch    # 1, each fiber's length when it jammed over its rest length; 0: free (not jammed)
bool[] fiber_lock_assumed       # true: jammed since before the first state of the stream: not seen, assumed 1
bool locks_assumed              # true: some jammed fiber's lock stretch is assumed (any of fiber_lock_assumed)

# Fiber strain (Note S1: a fiber's normal range is about 10 % strain, degraded beyond 20 %).
float64[] fiber_strain          # 1, each fiber's length along its segment over its rest length, minus 1 (fiber_names order)
float64 fiber_strain_limit      # 1, the scene's strain_limit for a jammed fiber
bool strain_over_limit          # true: a jammed fiber's strain is above fiber_strain_limit
