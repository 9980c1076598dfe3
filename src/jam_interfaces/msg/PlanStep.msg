# One step of a jam-timing plan: jam some fibers at the pressure the chamber is held at, then bring
# the chamber to this step's setpoint with the step's pattern jammed.
bool[] fiber_jammed             # every fiber jammed during the step, in Plan.command's fiber_names order
string[] jam_fibers             # fiber channels that jam at the start of the step
float64 jam_pressure            # Pa gauge: the chamber is held here until every jam_fibers vacuum passes jam_threshold
float64[] chamber_setpoint      # Pa gauge, in Plan.command's chamber_names order: the step's setpoint
float64[] lock_stretch          # 1, each fiber's predicted lock stretch (fiber_names order; 0: free)
geometry_msgs/Pose predicted_tip  # m, predicted tip pose at the end of the step, base frame
float64 jam_timeout             # s: a jam not confirmed within this ends the goal FAILED (the planner vents)
