# What the valve/pressure board measures. Published from start-up on, before any command,
# so that clients learn the channel names from it.
std_msgs/Header header          # stamp: time of the measurement
uint32 last_sequence            # sequence of the last command applied (0: none yet)

string[] fiber_names            # "<segment>/f<j>"
bool[] fiber_valve_open         # true: sleeve connected to the vacuum supply (jammed); false: vented
float64[] fiber_pressure        # Pa gauge, measured sleeve pressure (negative under vacuum)

string[] chamber_names          # "<segment>"
float64[] chamber_setpoint      # Pa gauge, the setpoint in force
float64[] chamber_pressure      # Pa gauge, measured chamber pressure

float64 supply_vacuum_pressure  # Pa gauge, measured vacuum reservoir pressure
bool vented                     # true: fail-safe state, every channel open to atmosphere, until a new command
float64 command_timeout         # s, the driver's watchdog: with no valid command for this long it vents
string[] faults                 # human-readable active faults and the last rejection reason; empty when healthy
