"""Type stubs of the native module (re-exported by ``regcloth``)."""

import os
import pathlib
from typing import Any, Literal, overload

import numpy as np
import numpy.typing as npt

__version__: str

_Path = str | os.PathLike[str]
_Array = npt.ArrayLike
_Color = Literal["none", "stretch", "speed", "distance"]

class DivergenceError(RuntimeError):
    """A run left the divergence guard's bounds."""

    step: int
    """The failing step, counted from 1 (as in the message)."""
    particle: int
    """The offending particle."""
    reason: Literal["non-finite", "speed", "stretch", "energy"]
    value: float | None
    """The speed (m/s), stretch ratio or energy gain (J) found; None for non-finite."""
    limit: float | None
    """The bound it exceeded."""
    spring: int | None
    """The over-stretched spring (reason "stretch")."""

def scenes() -> dict[str, str]:
    """The built-in scenes: name -> one-line description, in listing order."""

def load_scene(name_or_path: _Path) -> Scene:
    """A built-in scene by name, or a TOML scene file by path."""

class Scene:
    """A scene: structure, gravity, time settings and spring overrides.

    Assigning a field checks it at once (``ValueError`` naming the field and the value).
    """

    @staticmethod
    def from_toml(text: str) -> Scene:
        """Parses a TOML scene (the format of ``regcloth scenes --dump NAME``)."""
    def to_toml(self) -> str:
        """The TOML text, with the stiffness and damping overrides written into the springs."""
    def copy(self) -> Scene: ...
    def __copy__(self) -> Scene: ...
    def __deepcopy__(self, memo: Any) -> Scene: ...
    def __eq__(self, other: object) -> bool: ...
    name: str
    @property
    def description(self) -> str: ...
    dt: float
    """Time step of one substep, s."""
    substeps: int
    """Steps per frame."""
    frames: int
    """Frames of the scene's default run."""
    @property
    def frame_dt(self) -> float:
        """dt * substeps, s."""
    gravity: tuple[float, float, float]
    """Gravity acceleration, m/s²."""
    stiffness: float | None
    """Every spring's stiffness, N/m: the override, else the scene's own if uniform. None removes the override."""
    damping: float | None
    """Every spring's damping, N·s/m: as stiffness."""
    @property
    def particles(self) -> int:
        """Particle count of the built system."""

class Simulation:
    """A system built from a scene, a stepper and the scene's time step.

    Positions and velocities are read and written as (N, 3) float64 arrays, copied both ways.
    """

    def __init__(
        self,
        scene: Scene | _Path,
        stepper: str | None = None,
        model: Model | _Path | Literal["exact"] | None = None,
        assembly: Literal["superposed", "averaged"] | None = None,
        threads: int | None = None,
        *,
        newton_iterations: int | None = None,
        cg_tolerance: float | None = None,
        cg_max_iterations: int | None = None,
        max_stretch: float | None = None,
        max_speed: float | None = None,
        max_energy_gain: float | None = None,
    ) -> None: ...
    def step(self, n: int = 1) -> None:
        """n steps of dt; DivergenceError on divergence, KeyboardInterrupt on Ctrl-C."""
    def run_frames(self, n: int) -> None:
        """n frames of substeps steps each, as `regcloth simulate --frames n`."""
    def record(self, frames: int) -> npt.NDArray[np.float64]:
        """The current state then `frames` frames: a new (frames + 1, N, 3) array."""
    def _rust_run_frames(self, n: int) -> float: ...
    positions: npt.NDArray[np.float64]
    """(N, 3) positions, m; a copy. Assign an (N, 3) array to set them."""
    velocities: npt.NDArray[np.float64]
    """(N, 3) velocities, m/s; a copy. Assign an (N, 3) array to set them."""
    @property
    def masses(self) -> npt.NDArray[np.float64]: ...
    @property
    def pinned(self) -> npt.NDArray[np.bool_]: ...
    @property
    def springs(self) -> npt.NDArray[np.int64]:
        """(S, 2) particle indices of each spring."""
    @property
    def rest_lengths(self) -> npt.NDArray[np.float64]: ...
    @property
    def triangles(self) -> npt.NDArray[np.int64]:
        """(T, 3) triangles of the rendered surface."""
    @property
    def topology(self) -> str:
        """"points", "line" or "grid:WxH" (the exporters' topology)."""
    def energy(self) -> dict[str, float]:
        """kinetic, elastic, external, potential and total energy, J."""
    def solve_report(self) -> dict[str, float] | None:
        """The implicit integrator's linear-solve statistics, None for other steppers."""
    def __len__(self) -> int: ...
    @property
    def stepper(self) -> str: ...
    @property
    def dt(self) -> float: ...
    @property
    def substeps(self) -> int: ...
    @property
    def frame_dt(self) -> float: ...
    @property
    def steps(self) -> int: ...
    @property
    def time(self) -> float: ...

@overload
def generate(
    stiffness: float = 100.0,
    *,
    damping: float = 1.0,
    dt: float = 0.01,
    mass: float = 1.0,
    rest_length: float = 1.0,
    stretches: list[float] | None = None,
    steps: int = 500,
    noise: float = 0.0,
    seed: int = 0,
) -> dict[str, Any]: ...
@overload
def generate(
    stiffness: list[float],
    *,
    damping: float = 1.0,
    dt: float = 0.01,
    mass: float = 1.0,
    rest_length: float = 1.0,
    stretches: list[float] | None = None,
    steps: int = 500,
    noise: float = 0.0,
    seed: int = 0,
) -> list[dict[str, Any]]: ...
def fit(
    X: _Array,
    Y: _Array,
    regressor: Literal["linear"] = "linear",
    *,
    training: dict[str, Any] | None = None,
    solver: Literal["qr", "svd"] = "qr",
    scale_columns: bool = True,
    rcond: float = 1e-10,
) -> Model:
    """Least-squares fit of [de, dv] on [e, v] (with intercept)."""

class Model:
    """A learnt spring: (e, v) -> (de, dv) over one step."""

    @staticmethod
    def load(path: _Path) -> Model: ...
    @staticmethod
    def from_json(text: str) -> Model: ...
    def to_json(self) -> str: ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def linear(
        coefficients: _Array, intercept: _Array | None = None, *, training: dict[str, Any] | None = None
    ) -> Model:
        """From (2, 3) [intercept, e, v] rows, or scikit-learn's coef_ (2, 2) with intercept_ (2,)."""
    def predict(self, X: _Array) -> npt.NDArray[np.float64]:
        """(N, 2) [de, dv] for (N, 2) [e, v]."""
    @property
    def kind(self) -> str: ...
    @property
    def training(self) -> dict[str, Any]: ...
    @property
    def dt(self) -> float: ...
    @property
    def coefficients(self) -> npt.NDArray[np.float64] | None: ...
    @property
    def learnt_stiffness(self) -> float | None: ...
    @property
    def learnt_damping(self) -> float | None: ...
    @property
    def metrics(self) -> dict[str, Any] | None: ...

def write_gif(
    path: _Path,
    frames: _Array,
    *,
    topology: str | None = None,
    frame_dt: float = 0.0,
    fps: float = 30.0,
    max_frames: int = 300,
    size: tuple[int, int] = (800, 600),
    camera: tuple[float, float] = (30.0, 20.0),
    color_by: _Color = "none",
    label: str = "regcloth",
) -> None: ...
def write_glb(
    path: _Path,
    frames: _Array,
    *,
    topology: str | None = None,
    frame_dt: float = 0.0,
    fps: float = 30.0,
    max_frames: int = 300,
    label: str = "regcloth",
) -> None: ...
def write_obj(
    directory: _Path,
    frames: _Array,
    *,
    topology: str | None = None,
    frame_dt: float = 0.0,
    fps: float = 30.0,
    max_frames: int = 300,
    label: str = "regcloth",
) -> list[pathlib.Path]: ...
def write_html(
    path: _Path,
    frames: _Array,
    *,
    topology: str | None = None,
    frame_dt: float = 0.0,
    fps: float = 30.0,
    max_frames: int = 300,
    title: str = "regcloth",
) -> None: ...
def write_png(
    path: _Path,
    frames: _Array,
    *,
    frame: int | None = None,
    topology: str | None = None,
    frame_dt: float = 0.0,
    size: tuple[int, int] = (800, 600),
    camera: tuple[float, float] = (30.0, 20.0),
    color_by: _Color = "none",
    label: str = "regcloth",
) -> None: ...
def reproduce(
    out: _Path = "out", only: str | list[str] | None = None, *, config: _Path | None = None
) -> dict[str, Any]: ...
