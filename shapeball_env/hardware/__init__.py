"""Real-hardware backend: a shape display driven over a serial link, balls tracked by a camera.

Needs the ``hardware`` extra (opencv-python-headless, pyserial); the rest of the package imports
without it. Modules: ``protocol`` (wire format, docs/hardware-protocol.md), ``safety`` (host-side
limits), ``serial_link`` (pyserial transport), ``camera`` / ``tracker`` / ``homography`` (ball
positions from images), ``calibration``, ``hardware_config``, ``hardware_display`` (the ``Display``),
``envs`` (the registered hardware envs), ``emulator`` (a device stand-in over a pty and an MJPEG
stream) and the ``shapeball emulate | run | calibrate`` commands (``cli_*``).
"""
