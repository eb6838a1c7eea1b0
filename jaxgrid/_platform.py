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
# Known to jaxlib 0.10 (the range pyproject.toml pins); unknown XLA flags are fatal.
_YNN_FLAG = "--xla_cpu_experimental_ynn_fusion_type"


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
    """Add jaxgrid's CPU flags to ``XLA_FLAGS`` unless the user set them.

    Besides the device count, jaxgrid turns off XLA:CPU's experimental YNNPACK fusions
    (``--xla_cpu_experimental_ynn_fusion_type=``): the training loop consists of small
    elementwise fusions, which these library calls slow down and take longer to
    compile. ``JAXGRID_XLA_TUNING=0`` leaves that flag alone.
    """
    n = requested_cpu_devices()
    flags = os.environ.get("XLA_FLAGS", "")
    if n == 0:
        return
    if _DEVICE_FLAG not in flags:
        flags = f"{flags} {_DEVICE_FLAG}={n}"
    if os.environ.get("JAXGRID_XLA_TUNING", "1") != "0" and _YNN_FLAG not in flags:
        flags = f"{flags} {_YNN_FLAG}="
    os.environ["XLA_FLAGS"] = flags.strip()


def enable_compilation_cache(path: str | os.PathLike | None = None) -> str | None:
    """Keep compiled XLA programs on disk, so a rerun skips most compilation.

    Every distinct shape of a training loop takes one to three seconds to compile on a
    CPU; with the cache, a rerun of the same experiment loads them instead (the learner
    landscape: about 25 s warm instead of 39-52 s cold on 2 cores). The cache is JAX's own
    persistent compilation cache, keyed by program, jax version and XLA flags.

    ``path`` defaults to ``$JAXGRID_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxgrid/xla``, else
    ``~/.cache/jaxgrid/xla``. ``JAXGRID_CACHE_DIR=0`` turns it off (returns ``None``).
    Returns the folder in use. JAX opens its cache once per process, so after a first
    call a later one with another folder changes nothing and returns the first folder.
    The experiments and the ``jaxgrid`` command call this; library calls such as
    :func:`jaxgrid.train` never write to disk on their own.
    """
    import jax

    env = os.environ.get("JAXGRID_CACHE_DIR", "").strip()
    if path is None and env == "0":
        return None
    if path is None and env:
        path = env
    if path is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(base, "jaxgrid", "xla")
    path = os.fspath(path)
    current = jax.config.jax_compilation_cache_dir
    if current:
        return current
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # an unwritable cache only costs time
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return path
