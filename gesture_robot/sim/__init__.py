"""Simulated hardware: the servo emulator (virtual Dynamixel / Feetech servos behind a real
pseudo-terminal) and the MuJoCo world.

Submodules are imported on demand (`gesture_robot.sim.emulator`, `gesture_robot.sim.world`) so
that importing the package costs nothing and MuJoCo is only loaded where it is used.
"""

#: Cameras every model has after compiling (the MJCF's own, else placed by `body_model`): here,
#: not in `body_model` (MuJoCo), so that `render --camera` lists them without importing MuJoCo.
CAMERAS: tuple[str, ...] = ("front", "three_quarter")
