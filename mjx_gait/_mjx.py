"""Import ``mujoco.mjx`` once, without the "Failed to import warp" lines it prints
when the optional Warp backend is absent (we use ``impl="jax"`` only)."""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
