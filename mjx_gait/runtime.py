"""Process set-up for entry points (CLIs, tests, benchmarks) — never called at import.

``configure()`` must run before JAX creates its backend (the first array or
``jax.devices()`` call): it gives XLA one host (CPU) device per core so the
evaluator's batch is sharded over all cores, and turns on JAX's persistent
compilation cache so a second run does not recompile.
"""

from __future__ import annotations

import os

CACHE_ENV = "MJX_GAIT_CACHE_DIR"  #: where compiled XLA programs are kept
DEFAULT_CACHE_DIR = os.path.join(os.path.expanduser("~"), ".cache", "mjx_gait", "xla")
_DEVICE_FLAG = "--xla_force_host_platform_device_count"


def configure(host_devices: int | None = None, cache_dir: str | None = None) -> None:
    """Set the XLA host device count and enable the persistent compilation cache.

    Args:
      host_devices: CPU devices to expose; default: the number of usable cores.
        Ignored when the user has set ``XLA_FLAGS`` (their flags win).
      cache_dir: compilation cache folder; default ``$MJX_GAIT_CACHE_DIR`` or
        ``~/.cache/mjx_gait/xla``.  Pass ``""`` to disable.
    """
    if "XLA_FLAGS" not in os.environ:
        n = host_devices or _cores()
        os.environ["XLA_FLAGS"] = f"{_DEVICE_FLAG}={n}"
    import jax

    cache = os.environ.get(CACHE_ENV, DEFAULT_CACHE_DIR) if cache_dir is None else cache_dir
    if cache:
        os.makedirs(cache, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)
