"""regcloth: data-driven cloth simulation, from Python.

A learnt linear spring (fitted to a 1D spring integrated with semi-implicit Euler) replaces the
force computation and integration of a mass-spring cloth. This package is a thin layer over the
regcloth Rust library: the same scenes, steppers, fits and exporters as the ``regcloth``
command line, with numpy arrays in and out, and the same bits.

>>> import regcloth
>>> sim = regcloth.Simulation(regcloth.load_scene("paper-cloth-5"))
>>> sim.run_frames(10)
>>> sim.positions.shape
(25, 3)

Errors: invalid input raises ``ValueError`` (the message names the field and the value, as the
command line does), a missing file ``FileNotFoundError``, a diverged run
``regcloth.DivergenceError`` (with ``step``, ``particle`` and ``reason``). Long calls release
the GIL and stop on Ctrl-C with ``KeyboardInterrupt``.
"""

from ._regcloth import (
    DivergenceError,
    Model,
    Scene,
    Simulation,
    __version__,
    fit,
    generate,
    load_scene,
    reproduce,
    scenes,
    write_gif,
    write_glb,
    write_html,
    write_obj,
    write_png,
)

__all__ = [
    "DivergenceError",
    "Model",
    "Scene",
    "Simulation",
    "__version__",
    "fit",
    "generate",
    "load_scene",
    "reproduce",
    "scenes",
    "write_gif",
    "write_glb",
    "write_html",
    "write_obj",
    "write_png",
]
