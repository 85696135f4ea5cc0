"""gesture-robot: speech-driven co-speech gestures on a humanoid robot.

The flow is one-way (see README): audio -> model -> retarget -> control -> robot.
Only `gesture_robot.runtime` and `gesture_robot.cli` wire stages together.
"""

__version__ = "0.1.0"
