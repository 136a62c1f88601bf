"""Headless offscreen rendering: OpenGL backend choice and a one-pass RGB + depth renderer.

Why not ``mujoco.Renderer``: it needs one render pass per image kind, while ``mjr_readPixels`` returns the
colour and depth buffers of the *same* pass, which halves the cost of the front camera (rendering dominates
the step time on a CPU). Why a backend probe: ``MUJOCO_GL`` must name a working headless backend before the
first GL context is created, or MuJoCo falls back to GLFW, which fails without a display.

Contexts are created lazily by :class:`OffscreenRenderer` on first use, so an env can be built in the parent
and in ``AsyncVectorEnv`` workers (``forkserver``/``spawn``) alike; GL contexts must not cross a fork.
Renderers of models with the same visual assets (the sub-envs of one environment in a vector env) share one
GL context and ``MjrContext`` in a process: making one costs ~100 ms on llvmpipe (asset upload and shader
compilation on the first draw), ten times per environment in an image meta-test batch of 10.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import weakref
from typing import Any

import mujoco
import numpy as np

HEADLESS_BACKENDS = ("egl", "osmesa")
_PROBE = "from mujoco.{0} import GLContext; c = GLContext(8, 8); c.make_current(); c.free()"


def _backend_works(backend: str) -> bool:
    """Create a tiny context in a child process; a failed EGL init can poison PyOpenGL in this process."""
    env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
    probe = subprocess.run(
        [sys.executable, "-c", _PROBE.format(backend)], env=env, capture_output=True, timeout=60, check=False
    )
    return probe.returncode == 0


def select_gl_backend() -> str:
    """Return the OpenGL backend to use and export it as ``MUJOCO_GL`` (inherited by worker processes).

    A ``MUJOCO_GL`` set by the user is kept. Otherwise EGL is used if a context can be created, else OSMesa
    (both run on llvmpipe at the same speed on a CPU-only machine).
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if not chosen:
        chosen = next((b for b in HEADLESS_BACKENDS if _backend_works(b)), None)
        if chosen is None:
            raise RuntimeError(
                "No headless OpenGL backend works: install EGL (apt: libegl1 libegl-mesa0 libgl1-mesa-dri "
                "libopengl0) or OSMesa (apt: libosmesa6), or set MUJOCO_GL."
            )
        os.environ["MUJOCO_GL"] = chosen
    if chosen in HEADLESS_BACKENDS:
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    return chosen


def _gl_context(width: int, height: int) -> Any:
    backend = select_gl_backend()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    return GLContext(width, height)


# Model fields that ``mjr_makeContext`` uploads or sizes buffers from; models equal in all of them can be
# drawn from one MjrContext (the scene, built per model and data by ``mjv_updateScene``, carries the rest).
_ASSET_PREFIXES = ("mesh_", "hfield_", "tex_", "skin_", "mat_texid")


def _assets_key(model: mujoco.MjModel) -> str:
    digest = hashlib.blake2b(digest_size=16)
    for name in sorted(dir(model)):
        value = getattr(model, name) if name.startswith(_ASSET_PREFIXES) else None
        if isinstance(value, np.ndarray):
            digest.update(name.encode() + np.ascontiguousarray(value).tobytes())
    vis, stat = model.vis, model.stat
    scalars = [vis.global_.offwidth, vis.global_.offheight, vis.quality.offsamples, vis.quality.shadowsize]
    scalars += [vis.quality.numslices, vis.quality.numstacks, vis.quality.numquads, stat.extent]
    scalars += [vis.map.fogstart, vis.map.fogend, vis.map.haze, vis.map.shadowclip, vis.map.shadowscale]
    scalars += [*vis.rgba.fog, *vis.rgba.haze]
    digest.update(np.array(scalars, dtype=np.float64).tobytes())
    return digest.hexdigest()


class _SharedContext:
    """A GL context and the ``MjrContext`` of one asset set, counted by the renderers that use it."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.gl = _gl_context(model.vis.global_.offwidth, model.vis.global_.offheight)
        self.gl.make_current()
        self.mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.mjr)
        self.users = 0


_shared: dict[str, _SharedContext] = {}
_shared_pid = os.getpid()


def _acquire(model: mujoco.MjModel) -> tuple[str, _SharedContext]:
    global _shared_pid
    if os.getpid() != _shared_pid:  # a forked child: the parent's contexts are not ours to use or free
        _shared.clear()
        _shared_pid = os.getpid()
    key = _assets_key(model)
    if key not in _shared:
        _shared[key] = _SharedContext(model)
    _shared[key].users += 1
    return key, _shared[key]


def _release(key: str, context: _SharedContext) -> None:
    context.users -= 1
    if context.users == 0 and _shared.get(key) is context:
        del _shared[key]
        context.gl.make_current()
        context.mjr.free()
        context.gl.free()


class OffscreenRenderer:
    """Renders named cameras of one model into numpy arrays, creating the GL context on first use.

    Args:
        model: the compiled model; its ``vis.global_.offwidth/offheight`` bound the largest image.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._width = model.vis.global_.offwidth
        self._height = model.vis.global_.offheight
        self._shared: tuple[str, _SharedContext] | None = None
        self._finalizer: weakref.finalize | None = None  # _release, also run if dropped unclosed
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 10)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._option = mujoco.MjvOption()
        self._perturb = mujoco.MjvPerturb()
        extent = model.stat.extent
        self._near = model.vis.map.znear * extent
        self._far = model.vis.map.zfar * extent

    def _context(self) -> _SharedContext:
        if self._shared is None:
            self._shared = _acquire(self._model)
            self._finalizer = weakref.finalize(self, _release, *self._shared)
            self._finalizer.atexit = False  # GL teardown at interpreter exit raises on OSMesa
        context = self._shared[1]
        context.gl.make_current()
        return context

    def render(
        self, data: mujoco.MjData, camera_id: int, size: int, depth: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Render camera ``camera_id`` at ``size`` x ``size``.

        Returns ``(rgb uint8 (S, S, 3), depth float32 (S, S, 1) metres or None)``; both buffers come from the
        same pass. Depth is the distance along the optical axis; background pixels read as the far plane.
        """
        if size > min(self._width, self._height):
            raise ValueError(f"size {size} exceeds the offscreen buffer {self._width}x{self._height}")
        mjr = self._context().mjr
        self._camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(
            self._model,
            data,
            self._option,
            self._perturb,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        viewport = mujoco.MjrRect(0, 0, size, size)
        mujoco.mjr_render(viewport, self._scene, mjr)
        rgb = np.empty((size, size, 3), dtype=np.uint8)
        zbuf = np.empty((size, size), dtype=np.float32) if depth else None
        mujoco.mjr_readPixels(rgb, zbuf, viewport, mjr)
        rgb = np.ascontiguousarray(rgb[::-1])
        if zbuf is None:
            return rgb, None
        # OpenGL depth buffer -> metric depth (same formula as mujoco.Renderer).
        metres = self._near / (1.0 - zbuf[::-1] * (1.0 - self._near / self._far))
        return rgb, np.ascontiguousarray(metres[..., None], dtype=np.float32)

    def close(self) -> None:
        """Free the GL resources explicitly (OSMesa raises in ``__del__`` at interpreter exit otherwise)."""
        if self._finalizer is not None:
            self._finalizer()  # _release, once: a finalizer runs at most once
            self._shared = self._finalizer = None
