# Predicted state of every chain of the scene, from the measured valve state.
std_msgs/Header header          # frame_id: the base frame; stamp: of the ValveState used
string segment_model            # kinematic (the paper's rule) | equilibrium (finite fiber stiffness)
SegmentState[] segments         # every segment of the scene, in chain order
geometry_msgs/Pose tip          # tip of the (first) chain in the base frame, m
geometry_msgs/Pose[] chain_tips # tip of every chain (gripper: every fingertip), m
