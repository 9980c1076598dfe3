# Predicted axial stiffness of one jamming fiber (Note S2 minimal model).
string name                     # "<segment>/f<j>" or the fiber's name in the scene
bool jammed                     # vacuum magnitude above the jamming threshold
float64 vacuum_pressure         # Pa gauge, measured sleeve pressure used for the prediction (<= 0)
float64 jammed_stiffness        # N/m, pre-slip stiffness at this vacuum (eq 10 / eq 12, + k_m)
float64 unjammed_stiffness      # N/m, eq 9
float64 slip_force              # N, interface slip force (eq 17)
float64 post_slip_stiffness     # N/m, eq 10 with k_pp = 0
float64 stiffness               # N/m, the stiffness in force: jammed_stiffness if jammed, else unjammed_stiffness
# Load on the fiber in its segment (chain fibers only; from the equilibrium segment model, Note S2 springs,
# whatever segment_model poses the actuator: the kinematic rule has inextensible fibers and no tension)
bool taut                       # the fiber is in tension
float64 extension               # m, L (lam_j - 1); < 0: shorter than at rest (slack)
float64 tension                 # N, >= 0
float64 slip_tension            # N, the tension at which it slips at its vacuum (eq 17); inf: never
float64 slip_usage              # 1, tension / slip_tension (the planner keeps it below 1 - slip_margin)
