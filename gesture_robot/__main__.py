"""Allow `python -m gesture_robot`."""

from gesture_robot.cli import main

raise SystemExit(main())
