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

import dataclasses
import importlib.util
import mmap
import os

_DEVICE_FLAG = "--xla_force_host_platform_device_count"


@dataclasses.dataclass(frozen=True)
class XlaOption:
    """One XLA:CPU option jaxgrid sets, with where it was measured and why.

    ``flag`` goes into ``XLA_FLAGS``; ``names`` are the option names that must appear in
    the installed jaxlib for the flag to be set (an unknown flag or extra-option key
    makes XLA abort the process); ``jaxlib`` is the lowest jaxlib version it was
    measured on; ``why`` the measurement; ``isa`` a CPU feature it needs (as
    :func:`cpu_info` names them).
    """

    flag: str
    names: tuple[str, ...]
    jaxlib: tuple[int, int]
    why: str
    isa: str = ""  # a CPU feature flag the option needs ("": any CPU)

    @property
    def key(self) -> str:
        """What the flag sets: the flag name, or ``xla_backend_extra_options`` key."""
        return self.names[-1]


#: The options jaxgrid's import adds to ``XLA_FLAGS`` (``JAXGRID_XLA_TUNING=0``: none).
#: They apply to every JAX computation of the process. Measured with
#: ``experiments/benchmark.py`` on a 2-core x86-64 (AVX-512) machine, jaxlib 0.10.2.
XLA_OPTIONS = (
    XlaOption(
        "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000",
        ("xla_backend_extra_options", "xla_cpu_small_while_loop_byte_threshold"),
        (0, 10),
        "compile each block's scatter-free step loop into one kernel instead of one thunk "
        "per operation per step: together with the next option, 4x4 grid 1.6 s -> 0.6 s "
        "(10^4 seeds x 1000 episodes), 0.5x -> 1.3x the Numba loop",
    ),
    XlaOption(
        "--xla_cpu_use_fusion_emitters=false",
        ("xla_cpu_use_fusion_emitters",),
        (0, 10),
        "expand scatters into loops, so that loops over large tables (windy grid, "
        "FrozenLake 8x8) and the record flushes hoist too: 4x4 grid 0.9 s -> 0.6 s with "
        "the option above",
    ),
    XlaOption(
        "--xla_cpu_prefer_vector_width=512",
        ("xla_cpu_prefer_vector_width",),
        (0, 10),
        "use 512-bit vectors where the CPU has them (16 lanes per instruction): 4x4 grid "
        "0.62 s -> 0.56 s (Intel AVX-512); set only on CPUs with AVX-512 (on an AVX2 AMD "
        "EPYC, 256 and 512 measured the same)",
        isa="avx512f",
    ),
    XlaOption(
        "--xla_cpu_experimental_ynn_fusion_type=",
        ("xla_cpu_experimental_ynn_fusion_type",),
        (0, 10),
        "no YNNPACK library fusions: the loop is small elementwise fusions, which these "
        "calls slow down and take longer to compile",
    ),
)


def _jaxlib_version() -> tuple[int, ...] | None:
    try:
        from importlib.metadata import version

        return tuple(int(p) for p in version("jaxlib").split(".")[:2])
    except Exception:  # noqa: BLE001 - not installed or an unusual version string
        return None


def _jaxlib_binaries() -> list[str]:
    """The shared libraries of the installed jaxlib (without importing it)."""
    spec = importlib.util.find_spec("jaxlib")
    if spec is None or not spec.submodule_search_locations:
        return []
    folder = list(spec.submodule_search_locations)[0]
    libs = [os.path.join(folder, f) for f in os.listdir(folder) if f.endswith((".so", ".pyd"))]
    return sorted(libs, key=os.path.getsize, reverse=True)


def known_option_names(names: set[str]) -> set[str]:
    """The subset of ``names`` that appear in the installed jaxlib's binaries.

    XLA aborts the process on an unknown flag, so each option is checked in the library
    itself (a memory-mapped search, about 30 ms) rather than assumed from the version.
    """
    found: set[str] = set()
    for path in _jaxlib_binaries():
        try:
            with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
                found |= {n for n in names - found if m.find(n.encode()) >= 0}
        except (OSError, ValueError):
            continue
        if found == names:
            break
    return found


def tuning_options() -> list[XlaOption]:
    """The :data:`XLA_OPTIONS` that the installed jaxlib knows and is recent enough for,
    and whose CPU feature this CPU has."""
    version = _jaxlib_version()
    cpu = cpu_info()
    isa = set(cpu.isa) if cpu.vector_bits >= 512 else set(cpu.isa) - {"avx512f"}
    wanted = [o for o in XLA_OPTIONS if version is not None and version >= o.jaxlib
              and (not o.isa or o.isa in isa)]
    known = known_option_names({n for o in wanted for n in o.names})
    return [o for o in wanted if set(o.names) <= known]


#: The CPU features :func:`cpu_info` reports (the vector ISAs the step loop's speed
#: depends on).
ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl")


@dataclasses.dataclass(frozen=True)
class CpuInfo:
    """What jaxgrid's choices depend on: the CPU model, vector ISA and data caches."""

    model: str
    isa: tuple[str, ...]  # the ISA_FLAGS this CPU has
    caches: dict[str, int]  # bytes per core of "L1d", "L2", "L3" where known

    @property
    def vector_bits(self) -> int:
        """Widest vector registers XLA may use: 512 with AVX-512, 256 with AVX2, else 128,
        capped by ``--xla_cpu_max_isa`` in ``XLA_FLAGS`` (e.g. ``AVX2`` on an AVX-512
        CPU, to measure what an AVX2 machine would run)."""
        bits = 512 if "avx512f" in self.isa else 256 if "avx2" in self.isa else 128
        return min(bits, max_isa_bits())


def max_isa_bits() -> int:
    """The vector width ``--xla_cpu_max_isa`` in ``XLA_FLAGS`` allows (512 if not set)."""
    for word in os.environ.get("XLA_FLAGS", "").split():
        if word.startswith("--xla_cpu_max_isa="):
            isa = word.split("=", 1)[1].upper()
            return 512 if isa.startswith("AVX512") else 256 if isa.startswith("AVX") else 128
    return 512


_CPU: list[CpuInfo] = []


def _cache_sizes() -> dict[str, int]:
    sizes: dict[str, int] = {}
    root = "/sys/devices/system/cpu/cpu0/cache"
    try:
        entries = sorted(os.listdir(root))
    except OSError:
        return sizes
    for entry in entries:
        try:
            def read(name: str, entry: str = entry) -> str:
                with open(os.path.join(root, entry, name)) as f:
                    return f.read().strip()
            level, kind, size = read("level"), read("type"), read("size")
        except OSError:
            continue
        if kind == "Instruction":
            continue
        mult = {"K": 2**10, "M": 2**20, "G": 2**30}.get(size[-1:], 1)
        digits = size.rstrip("KMG")
        if digits.isdigit():
            sizes["L1d" if level == "1" else f"L{level}"] = int(digits) * mult
    return sizes


def cpu_info() -> CpuInfo:
    """This machine's CPU model, vector ISA (:data:`ISA_FLAGS`) and cache sizes, read from
    ``/proc/cpuinfo`` and ``/sys`` on Linux (elsewhere the model from :mod:`platform` and
    no flags). Read once per process."""
    if _CPU:
        return _CPU[0]
    import platform

    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and value.strip():
                    model = value.strip()
                elif key == "flags":
                    flags = set(value.split())
                    break
    except OSError:
        pass
    _CPU.append(CpuInfo(model, tuple(f for f in ISA_FLAGS if f in flags), _cache_sizes()))
    return _CPU[0]


#: Choices the autotune made in this process (:mod:`jaxgrid.engine.strategy`), by
#: configuration; :func:`describe` reports them.
TUNED: dict[str, dict] = {}


def describe() -> dict:
    """What this process runs on and what jaxgrid chose for it: the CPU
    (:func:`cpu_info`), jaxlib, ``XLA_FLAGS`` and the XLA options jaxgrid added, the
    host devices, the autotune's mode (``JAXGRID_AUTOTUNE``) and every choice it made so
    far (strategy, timings, and whether measured, read from the cache or the default)."""
    cpu = cpu_info()
    version = _jaxlib_version()
    flags = os.environ.get("XLA_FLAGS", "")
    return {
        "cpu": cpu.model, "isa": list(cpu.isa), "vector_bits": cpu.vector_bits,
        "caches": dict(cpu.caches), "cores": os.cpu_count(),
        "jaxlib": ".".join(map(str, version)) if version else None,
        "xla_flags": flags,
        "xla_options": [o.flag for o in XLA_OPTIONS if o.key in flags],
        "autotune": autotune_mode(),
        "tuned": {k: dict(v) for k, v in TUNED.items()},
    }


def autotune_mode() -> str:
    """``JAXGRID_AUTOTUNE``: ``"0"`` (the fixed default of the CPU), ``"1"`` (default:
    measure large runs) or ``"always"`` (measure every new configuration)."""
    raw = os.environ.get("JAXGRID_AUTOTUNE", "1").strip().lower() or "1"
    if raw not in ("0", "1", "always"):
        raise ValueError(f"JAXGRID_AUTOTUNE must be 0, 1 or always, got {raw!r}")
    return raw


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


#: ``XLA_FLAGS`` as the process had them before :func:`configure_host` added jaxgrid's
#: (empty until it runs): a child process started with these and other limits, such as
#: the benchmark's AVX2 pass, gets the options of its own limits, not the parent's.
USER_XLA_FLAGS: list[str] = []


def user_xla_flags() -> str:
    """``XLA_FLAGS`` without what jaxgrid's import added (see :data:`USER_XLA_FLAGS`)."""
    return USER_XLA_FLAGS[0] if USER_XLA_FLAGS else os.environ.get("XLA_FLAGS", "")


def configure_host() -> None:
    """Add jaxgrid's CPU settings to ``XLA_FLAGS``, leaving alone what the user set.

    The device count (``JAXGRID_CPU_DEVICES``, default: one device per core; 0 leaves
    ``XLA_FLAGS`` untouched) and, unless ``JAXGRID_XLA_TUNING=0``, the
    :data:`XLA_OPTIONS` the installed jaxlib knows. An option whose flag (or extra-option
    key) already appears in ``XLA_FLAGS`` is not added. Takes effect only if JAX has
    not created its CPU backend yet.
    """
    n = requested_cpu_devices()
    flags = os.environ.get("XLA_FLAGS", "")
    if not USER_XLA_FLAGS:
        USER_XLA_FLAGS.append(flags)
    if n == 0:
        return
    if _DEVICE_FLAG not in flags:
        flags = f"{flags} {_DEVICE_FLAG}={n}"
    if os.environ.get("JAXGRID_XLA_TUNING", "1").strip() != "0":
        for option in tuning_options():
            if option.key not in flags and not (
                    option.flag.startswith("--xla_backend_extra_options")
                    and "--xla_backend_extra_options" in flags):
                flags = f"{flags} {option.flag}"
    os.environ["XLA_FLAGS"] = flags.strip()


def enable_compilation_cache(
    path: str | os.PathLike | None = None, *, min_compile_secs: float = 0.5
) -> str | None:
    """Keep compiled XLA programs on disk, so a rerun skips most compilation.

    Every distinct shape of a training loop takes one to three seconds to compile on a
    CPU; with the cache, a rerun of the same experiment loads them instead (performance
    guide, "Appendix: measurements"). The cache is JAX's own
    persistent compilation cache, keyed by program, jax version and XLA flags.

    ``path`` defaults to ``$JAXGRID_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxgrid/xla``, else
    ``~/.cache/jaxgrid/xla``. ``JAXGRID_CACHE_DIR=0`` turns it off (returns ``None``).
    Programs that compile in less than ``min_compile_secs`` are not written (JAX's
    ``jax_persistent_cache_min_compile_time_secs``): loading them would not be faster.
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
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_secs))
    return path
