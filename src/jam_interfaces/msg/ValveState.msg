# What the valve/pressure board measures. Published from start-up on, before any command,
# so that clients learn the channel names from it.
std_msgs/Header header          # stamp: time of the measurement
uint32 last_sequence            # sequence of the last command applied (0: none yet)
string owner                    # ValveCommand.source that commands the board ('' : free, or an anonymous sender)
string driver                   # who publishes this: the valve driver's session id (its name and a part drawn at
                                # start-up): two ids at once in one namespace are two stacks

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
uint8[] fault_codes             # the type of each entry of faults, same order (FAULT_*): decisions read these

uint8 FAULT_LEAK=1              # a channel loses pressure to atmosphere
uint8 FAULT_STUCK=2             # a valve or regulator does not follow its command
uint8 FAULT_SENSOR=3            # a sensor out of its range
uint8 FAULT_OVERPRESSURE=4      # the board's own pressure limit tripped (it vented)
uint8 FAULT_SUPPLY=5            # vacuum or air supply out of range
uint8 FAULT_BOARD_WATCHDOG=6    # the board vented on its own watchdog (host silent)
uint8 FAULT_BOARD_REFUSED=7     # the board refused a frame or a write
uint8 FAULT_LINK_DOWN=8         # no connection to the board
uint8 FAULT_LINK_SILENT=9       # connected, but no measurement for longer than the link timeout
uint8 FAULT_LINK_DROPS=10       # frames dropped on the link (CRC, framing)
uint8 FAULT_SLOW=11             # a chamber off its setpoint for longer than settle_timeout
uint8 FAULT_REJECTED=12         # the driver rejected a command whole
uint8 FAULT_VENTED_WATCHDOG=13  # the driver's watchdog vented (no valid command for command_timeout)
uint8 FAULT_VENTED_REQUEST=14   # vented as asked: a vent command, the vent service, a release (at command_timeout),
                                # a lifecycle transition or shutdown
uint8 FAULT_VENTED_LINK=15      # vented because the link to the board was lost
uint8 FAULT_FOREIGN_SOURCE=16   # a command from a source other than the owner was refused (names both)
uint8 FAULT_BOARD_VENTED=17     # the board vented on its own, not on its watchdog (an e-stop, a local vent)
uint8 FAULT_VENTED_BOARD=18     # vented because the board vented by itself or started a new session (reboot)
uint8 FAULT_UNKNOWN=255         # a fault without a type
