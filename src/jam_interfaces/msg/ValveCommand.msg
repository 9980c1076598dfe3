# A complete command to the valve/pressure board. Applied whole or not at all.
std_msgs/Header header          # stamp: when the command was issued; frame_id unused
uint32 sequence                 # increasing per sender; echoed as ValveState.last_sequence. A command
                                # resent with the sequence and content last applied is a heartbeat: it
                                # only feeds the driver's watchdog (and does not leave the vented state)
string source                   # who sends it: a session id a planner draws at start-up. The driver serves one
                                # source at a time (ValveState.owner); others are refused until it vents
bool vent                       # true: vent every channel now (stop); the fields below are then ignored
bool release                    # true: the sender hands the board back (release): the board keeps the last
                                # command until command_timeout, then vents as asked (not a fault); another
                                # source may claim it at once. The fields below are then ignored

# Fiber vacuum valves, JointState style: parallel arrays, names "<segment>/f<j>".
# A fiber not named keeps its current state. true = connect the sleeve to the vacuum supply.
string[] fiber_names
bool[] fiber_jammed
float64 vacuum_pressure         # Pa gauge, vacuum level requested for jammed fibers, in [-E, 0)
float64[] fiber_vacuum          # Pa gauge, optional per-fiber vacuum, parallel to fiber_names (empty: vacuum_pressure
                                # for every jammed fiber); only for boards that report per-fiber vacuum

# Chamber pressure setpoints, names "<segment>" (seg0, seg1, ...). A chamber not named keeps its setpoint.
string[] chamber_names
float64[] chamber_pressure      # Pa gauge, >= 0 and <= the board's safe maximum
