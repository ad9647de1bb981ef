"""Real-hardware backend: a shape display driven over a serial link, balls tracked by a camera or another tracker.

Needs the ``hardware`` extra (opencv-python-headless, pyserial); the rest of the package imports
without it. Modules: ``adapter`` (the device-adapter interface the safety layer drives: open, send
heights, status, heartbeat, close, and its ``DeviceInfo`` / ``Status``), its adapters (protocol v1:
``actuator_link`` over ``serial_link`` in the ``protocol`` wire format, docs/hardware-protocol.md;
``ascii_link``, a line-based example, docs/connect-your-display.md), ``link_adapters`` (the config's
choice, a lab's own class by dotted path), ``link_errors``, ``actuator_session`` (the host's safety
layer above any adapter: ``safety`` clamp and slew limits, ``heartbeat``, flat ramp),
``ball_source`` (the ball-tracking interface the display reads: ball states in surface pixels,
unseen times, update rate), ``ball_sources`` (the config's choice of tracker, a lab's own by dotted
path; ``plugin_class`` checks such classes for both), ``camera`` / ``tracker`` / ``homography`` /
``ball_tracking`` (ball positions from images, the default), ``udp_tracker`` (positions from a
motion-capture system), ``lens_calibration`` (camera matrix and distortion from board views),
``calibration`` (homography and colours), ``scheduler`` (control periods), ``reset_strategies``,
``hardware_config``, ``hardware_display`` (the ``Display`` composed of them), ``envs`` (the
registered hardware envs), ``live_view`` / ``view_overlay`` (what the host sees, served on
127.0.0.1), ``emulator`` (a device stand-in over a pty and an MJPEG stream, in real time or
lock-step) and the ``shapeball emulate | run | calibrate`` commands (``cli_*``).
"""

import sys


def needs_hardware_extra(run):
    """Wrap a ``shapeball`` subcommand so a missing cv2/pyserial gives a clear message and exit 2."""

    def guarded(args) -> int:
        try:
            return run(args)
        except ModuleNotFoundError as e:
            if e.name not in ("cv2", "serial"):
                raise
            print(
                f"shapeball {args.command}: needs {e.name!r}; install the hardware extra: pip install -e '.[hardware]'",
                file=sys.stderr,
            )
            return 2

    return guarded
