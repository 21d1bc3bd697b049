"""Simulation: error models, the virtual robot and the virtual laser tracker."""
