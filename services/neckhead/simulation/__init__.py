"""The closed loop: the character in its world (gaze, face, scenarios, the control loop).

Framework-free (numpy + mujoco); the simulation service's edge builds on it. It sits above the biomech core
(which never imports it) and below the controllers (`neckhead.control`). See docs/architecture.md.
"""
