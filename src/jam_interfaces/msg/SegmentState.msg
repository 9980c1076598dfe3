# Constant-curvature state of one actuator segment (Note S3).
uint8 MODE_EXTEND=0             # no fiber jammed: pure extension
uint8 MODE_BEND=1               # jammed fibers on an arc < pi: bends toward its midpoint
uint8 MODE_LOCKED=2             # jammed fibers cover pi or more: neither extends nor bends

string name                     # segment name, "seg0", ...
uint8 mode
float64 chamber_pressure        # Pa gauge, measured
float64 stretch                 # 1, axial stretch lambda of the free generator (eq 28)
float64 curvature               # 1/m
float64 bend_direction          # rad, in the segment base xy-plane from x, CCW about z
float64 bend_angle              # rad
float64 arc_length              # m, centreline length
geometry_msgs/Pose tip          # segment tip in the actuator base frame (header frame), m
