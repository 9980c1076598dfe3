# The planner's execution of the plan it follows, in typed fields (topic execution_state, latched:
# a late subscriber gets the last one). Published with every execution_status line and when a plan
# starts. Decisions read phase, event, outcome and fault_codes; message is the same line as
# execution_status, for people only.
std_msgs/Header header          # stamp: when it was published; frame_id: the base frame

uint8 IDLE=0                    # nothing held (start-up, or after a release)
uint8 SETTLING=1                # a command was sent: waiting for the board, trimming until the pose is on the plan
uint8 HOLDING=2                 # reached or held approximate: the heartbeat keeps it, the closed loop trims drift
uint8 HOLDING_BLIND=3           # held, but no valve_state for execution_timeout: still sending for a driver that returns
uint8 FAILED=4                  # not followed any more: the heartbeat stopped, the driver vents
uint8 STOPPED=5                 # vented on request (the stop service, or a cancel with cancel_action vent)
uint8 phase

# What this message reports.
uint8 EVENT_STARTED=0           # a plan was sent (plan_sequence is its command's sequence)
uint8 EVENT_TRIM=1              # the setpoints were trimmed (settling, or a hold that drifted)
uint8 EVENT_REACHED=2           # the pose (or the applied command) is on the plan: held
uint8 EVENT_ACHIEVABLE=3        # held within the achievable: a setpoint at its bound, or the trims cannot do more
uint8 EVENT_OPEN_LOOP=4         # held with closed_loop off, the pose off the plan by more than the tolerance
uint8 EVENT_ON_MODEL=5          # held on the model's pose: tip_feedback measured, and no fresh tip came
uint8 EVENT_FAILED=6            # failed: pressure or pattern not reached, command not applied, no valve_state
uint8 EVENT_FAILED_VENTED=7     # failed: the board is vented (fault_codes: why)
uint8 EVENT_FAILED_FAULT=8      # failed: a stuck valve or a sensor out of range (fault_codes)
uint8 EVENT_STOPPED=9           # vented on request
uint8 EVENT_RELEASED=10         # let go on request (or nothing was held)
uint8 EVENT_BLIND=11            # the hold went blind (phase HOLDING_BLIND)
uint8 EVENT_STATES_BACK=12      # valve_state back after a blind spell
uint8 EVENT_COMMAND_LOST=13     # the board reports another command than the held one: re-sending it
uint8 EVENT_FOREIGN_OWNER=14    # another source commands the board: this plan's command is refused
uint8 EVENT_FIBERS_OFF_PLAN=15  # the measured fibers differ from the plan
uint8 EVENT_LIMITED=16          # a hold trim is limited by the setpoint bounds
uint8 EVENT_TIP_NOTE=17         # the measured tip's error while the model's pose is held (tip_feedback model)
uint8 EVENT_TIPS_MISSING=18     # no fresh measured tip: judged on the model (tip_feedback measured)
uint8 EVENT_TIPS_BACK=19        # fresh measured tips again
uint8 EVENT_REPLANNING=20       # the trims cannot remove the measured error: re-planning with a corrected model
uint8 EVENT_REPLANNED=21        # a re-plan was sent (a new plan_sequence)
uint8 EVENT_REPLAN_REFUSED=22   # the corrected model has no plan: the target is reported approximate
uint8 EVENT_CONFLICT=23         # two stacks share the namespace: new targets are not executed
uint8 event

# How following the current plan went (the reach_target result's outcomes); kept in later messages
# about the same plan until another outcome replaces it.
uint8 OUTCOME_REACHED=0
uint8 OUTCOME_HELD_APPROXIMATE=1
uint8 OUTCOME_FAILED=4
uint8 OUTCOME_CANCELED=5        # stopped or released
uint8 OUTCOME_NONE=255          # none yet
uint8 outcome

uint32 plan_sequence            # ValveCommand.sequence of the plan's first command (Plan.command.sequence); 0: none
uint32 command_sequence         # ValveCommand.sequence of the command held now (a trim has a new one)
uint32 trims                    # trims of the current plan so far (settling and holding)
float64 predicted_error         # m, the model's tip from the filtered measured pressures vs the plan (NaN: not judged)
float64 measured_error          # m, the filtered measured tip vs the target (NaN: no fresh measurement)
uint8[] fault_codes             # ValveState FAULT_* codes behind EVENT_FAILED_VENTED / EVENT_FAILED_FAULT
string message                  # the execution_status line, for people
