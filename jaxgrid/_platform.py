"""Host configuration that must happen before JAX initialises its backends.

JAX on CPU exposes a single device unless XLA is told otherwise, which would leave
all but one core idle. Importing :mod:`jaxgrid` therefore asks XLA for one host
device per core (``--xla_force_host_platform_device_count``) so that the seed axis
of a sweep can be sharded across cores. Set ``JAXGRID_CPU_DEVICES=N`` to choose N,
or ``JAXGRID_CPU_DEVICES=0`` to leave ``XLA_FLAGS`` untouched. The setting only
takes effect if JAX has not yet created its CPU backend; :func:`jaxgrid.devices`
reports what was obtained.
"""

from __future__ import annotations

import os

_DEVICE_FLAG = "--xla_force_host_platform_device_count"


def requested_cpu_devices() -> int:
    """Number of host CPU devices jaxgrid asks XLA for (0 means "do not touch")."""
    raw = os.environ.get("JAXGRID_CPU_DEVICES", "").strip()
    if raw:
        try:
            n = int(raw)
        except ValueError as err:
            raise ValueError(
                f"JAXGRID_CPU_DEVICES must be a non-negative integer, got {raw!r}"
            ) from err
        if n < 0:
            raise ValueError(f"JAXGRID_CPU_DEVICES must be a non-negative integer, got {raw!r}")
        return n
    return os.cpu_count() or 1


def configure_host_devices() -> None:
    """Add the host-device-count flag to ``XLA_FLAGS`` unless the user set one."""
    n = requested_cpu_devices()
    flags = os.environ.get("XLA_FLAGS", "")
    if n == 0 or _DEVICE_FLAG in flags:
        return
    os.environ["XLA_FLAGS"] = f"{flags} {_DEVICE_FLAG}={n}".strip()
