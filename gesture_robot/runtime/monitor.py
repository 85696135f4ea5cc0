"""Slow monitor: servo temperatures, voltages and hardware errors a few times a second at most.

Why its own thread: health reads cost wire time (one read per servo), which must never delay a
control cycle; the bus's lock serialises them with the control loop's sync writes. Problems are
logged once when they appear and once when they clear, never every poll.
"""

from __future__ import annotations

import logging
import threading

from gesture_robot.robot.bus import ServoBus, ServoHealth

log = logging.getLogger(__name__)

#: Warn above this servo temperature (°C): Dynamixel X-series default Temperature Limit is 80 °C
#: (ROBOTIS e-Manual, XL430 control table); warn 10 °C before it.
TEMPERATURE_WARN_C = 70.0


class HealthMonitor(threading.Thread):
    def __init__(self, bus: ServoBus, stop: threading.Event, period_s: float = 1.0):
        super().__init__(name="monitor", daemon=True)
        self.bus = bus
        self.stop_event = stop
        self.period_s = period_s
        self.latest: list[ServoHealth] = []
        self._reported: dict[str, str] = {}

    def _problems(self, health: ServoHealth) -> str:
        words = list(health.errors)
        if not health.responding:
            words.append("not responding")
        if health.temperature_c is not None and health.temperature_c >= TEMPERATURE_WARN_C:
            words.append(f"hot ({health.temperature_c:.0f} °C)")
        return ", ".join(words)

    def poll_once(self) -> None:
        try:
            self.latest = self.bus.read_health()
        except Exception as exc:  # a monitor must never take the daemon down
            log.debug("health read failed: %s", exc)
            return
        for health in self.latest:
            problem = self._problems(health)
            previous = self._reported.get(health.joint_name, "")
            if problem and problem != previous:
                log.warning("servo %s: %s", health.joint_name, problem)
            elif previous and not problem:
                log.warning("servo %s: ok again", health.joint_name)
            self._reported[health.joint_name] = problem

    def run(self) -> None:
        while not self.stop_event.wait(self.period_s):
            self.poll_once()
