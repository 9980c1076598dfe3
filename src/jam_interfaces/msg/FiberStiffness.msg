# Predicted axial stiffness of one jamming fiber (Note S2 minimal model).
string name                     # "<segment>/f<j>" or the fiber's name in the scene
bool jammed                     # vacuum magnitude above the jamming threshold
float64 vacuum_pressure         # Pa gauge, measured sleeve pressure used for the prediction (<= 0)
float64 jammed_stiffness        # N/m, pre-slip stiffness at this vacuum (eq 10 / eq 12, + k_m)
float64 unjammed_stiffness      # N/m, eq 9
float64 slip_force              # N, interface slip force (eq 17)
float64 post_slip_stiffness     # N/m, eq 10 with k_pp = 0
float64 stiffness               # N/m, the stiffness in force: jammed_stiffness if jammed, else unjammed_stiffness
