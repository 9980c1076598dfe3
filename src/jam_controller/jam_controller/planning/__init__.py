"""The planner's pure side (no rclpy): what the planner node plans, sends and reports.

- :mod:`.scene_planner`: a target in, a plan out (the scene's solvers, the fiber limits, the model
  corrected by measured tips);
- :mod:`.tip_model`: the planned chains' tips from a measured state, with the scene's segment model;
- :mod:`.plan_runner`: following plans: the execution policy's decisions carried out through the
  node's outputs;
- :mod:`.plan_messages`: plans to messages (Plan, ValveCommand, ExecutionState, the action's feedback);
- :mod:`.outcomes`: the execution policy's phases and outcomes as the wire's codes;
- :mod:`.measured_tips`: the measured tips, per chain;
- :mod:`.parameters`: the planner node's parameters.

The execution policy itself is :mod:`jam_controller.execution`.
"""
