"""A stand-in for the physical display: the device side of the serial protocol on a pseudo-terminal,
the PyBullet simulator as the physics, and an MJPEG camera stream on 127.0.0.1 rendered from it."""

from .device import DeviceEmulator, EmulatorConfig

__all__ = ["DeviceEmulator", "EmulatorConfig"]
