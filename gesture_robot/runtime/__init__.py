"""The live daemon: threads that take speech in and put gestures out on a bus in real time.

Modules, one concept each: `clocks` (real and virtual time), `scheduler` (absolute-deadline
loop), `latency` (latency / jitter / miss statistics), `watchdog` (stage stalls), `recorder`
(--record OUT.npz), `signals` (SIGINT/SIGTERM), `pipeline` (features + model stage),
`control_loop` (retarget + safety + bus stage), `monitor` (slow servo health), `daemon` (wiring),
`api` (local HTTP control).
"""
