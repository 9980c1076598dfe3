"""jam_controller: the planner and the simulated valve driver of the jamming-fiber stack.

The pure planner core is :mod:`jam_controller.solver` (numpy/scipy only, no ROS); import
it explicitly (``from jam_controller.solver import ChainSolver``). Nothing is imported
eagerly here so that importing the package stays cheap for the nodes and the tools.
"""
