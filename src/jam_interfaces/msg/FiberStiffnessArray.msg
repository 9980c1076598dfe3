std_msgs/Header header          # stamp: of the ValveState the prediction was computed from
string segment_model            # kinematic | equilibrium: the segment model of the scene (planner and model agree)
FiberStiffness[] fibers
# Force-displacement curve of the first fiber at its current vacuum (scenes that ask for it; else empty)
float64[] curve_extension       # m
float64[] curve_force           # N
