"""Servo buses: one `ServoBus` interface, thin vendor implementations (the last stage of the flow).

- `bus`: the `ServoBus` contract (radians in robot joint order outside, ticks inside).
- `dynamixel.DynamixelBus`: protocol 2.0 X-series (and, for protocol 1.0 robot files, the
  `dynamixel_p1.DynamixelProtocol1Bus` for AX/MX) on dynamixel-sdk.
- `feetech.FeetechBus`: STS / SCS on scservo_sdk (one byte order per process).
- `transaction.SdkServoBus`: what all of them share (lock, retries, silent servos, alerts,
  reconnect, the SDK wire calls); `transaction.Protocol1LayoutBus`: what 1.0 and Feetech share.
- `control_tables`, `ticks`, `serial_port`, `latency`: register maps, rad <-> ticks, our
  packet timeouts, the FTDI latency-timer check.

The vendor buses are imported from their modules (`from gesture_robot.robot.dynamixel import
DynamixelBus`) so that importing this package does not load the SDKs.
"""

from gesture_robot.robot.bus import ServoBus, ServoHealth, ServoInfo

__all__ = ["ServoBus", "ServoHealth", "ServoInfo"]
