"""pyserial URL handler ``emulated://ROBOT?options``: a serial port wired to an emulated LX servo bus.

:func:`ffksm_lite.rig.bus.open_port` registers this module with pyserial, so the driver opens the
emulator exactly as it opens ``/dev/ttyUSB0``. Options (all optional): ``speed`` (emulated
seconds per second), ``drop`` and ``corrupt`` (reply fault probabilities), ``dead`` (comma-separated
servo ids that never answer), ``kill`` (``ID:N``: servo ID goes silent after N packets), ``echo`` (1: echo transmitted bytes, as one-wire adapters do),
``seed``, and the emulated camera's room: ``clutter`` (1: static boxes behind the arm), ``lighting``
(brightness drift amplitude), ``noise`` (sensor noise SD), ``nofr`` (no-frame probability). Example: ``emulated://arm2?drop=0.2&echo=1&seed=3``. The emulator itself is
:class:`ffksm_lite.rig.emulator.EmulatedServoBus`, reachable as ``port.emulator``.

Explained in chapter 9 (``notebooks/09_real_robot``).
"""

from __future__ import annotations

import time
import urllib.parse

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from ffksm_lite.rig.emulator import EmulatedServoBus, EmulatorConfig


def parse_url(url: str) -> EmulatorConfig:
    """``emulated://arm2?drop=0.1`` -> :class:`EmulatorConfig`; SerialException on anything unknown."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "emulated" or not parts.netloc:
        raise SerialException(f"expected emulated://ROBOT[?options], got {url!r}")
    kw: dict = {"robot": parts.netloc}
    try:
        for key, values in urllib.parse.parse_qs(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query)).items():
            v = values[-1]
            if key in ("speed", "drop", "corrupt", "lighting", "noise", "nofr"):
                kw[key] = float(v)
            elif key == "dead":
                kw[key] = tuple(int(x) for x in v.split(",") if x)
            elif key in ("echo", "clutter"):
                kw[key] = v not in ("0", "false", "")
            elif key == "kill":
                sid, n = v.split(":")
                kw[key] = (int(sid), int(n))
            elif key == "seed":
                kw[key] = int(v)
            else:
                raise ValueError(f"unknown option {key!r}")
    except ValueError as exc:
        raise SerialException(
            f"{url!r}: {exc} (options: speed, drop, corrupt, dead, kill, echo, seed, clutter, lighting, noise, nofr)"
        ) from exc
    try:
        return EmulatorConfig(**kw)
    except ValueError as exc:
        raise SerialException(f"{url!r}: {exc}") from exc


class Serial(SerialBase):
    """What pyserial's ``serial_for_url`` returns for an ``emulated://`` URL."""

    def __init__(self, *args, **kwargs):
        self.emulator: EmulatedServoBus | None = None
        self._rx = bytearray()
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self.is_open:
            raise SerialException("port already open")
        if self._port is None:
            raise SerialException("port must be configured before it can be used")
        try:
            self.emulator = EmulatedServoBus(parse_url(self._port))
        except (FileNotFoundError, KeyError, ValueError) as exc:
            raise SerialException(f"{self._port!r}: cannot start the emulator: {exc}") from exc
        self.is_open = True
        self._rx.clear()

    def close(self) -> None:
        if self.emulator is not None:
            self.emulator.close()
            self.emulator = None
        self.is_open = False

    def _reconfigure_port(self) -> None:
        pass

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        return len(self._rx)

    def write(self, data) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        data = bytes(data)
        time.sleep(10.0 * len(data) / self._baudrate)  # 10 bits per byte on the wire
        self._rx += self.emulator.receive(data)
        return len(data)

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise PortNotOpenError()
        if not self._rx and self._timeout:
            time.sleep(self._timeout)  # nothing is coming: a real port waits out its timeout
        out = bytes(self._rx[:size])
        del self._rx[:size]
        return out

    def reset_input_buffer(self) -> None:
        self._rx.clear()

    def reset_output_buffer(self) -> None:
        pass
