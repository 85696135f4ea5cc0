"""Servo buses: one `ServoBus` interface, thin vendor implementations (the last stage of the flow)."""

from gesture_robot.robot.bus import ServoBus, ServoHealth, ServoInfo

__all__ = ["ServoBus", "ServoHealth", "ServoInfo"]
