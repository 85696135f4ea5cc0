"""Local control API for dialogue systems: HTTP + JSON on loopback (see `server`)."""
