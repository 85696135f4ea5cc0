"""Offline video of the simulated robot gesturing to speech (`gesture-robot render`).

It sits above the model, the runtime and the simulation: `render.render_video` runs the model
over a speech file, plays the result through the runtime's control loop on the MuJoCo robot
(`runtime.offline`), and draws frames (`skeleton`, `captions`) into an MP4 with the audio.
`gesture_robot.sim` (emulator, MuJoCo world, MujocoBus) imports none of it.
"""
