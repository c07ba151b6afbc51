"""vsvision: image-based visual servoing that tracks camera trajectories in image space.

Reproduces Berry, Martinet & Gallice, *Visual feedback in camera motion generation*, on a real
pixel pipeline. ``import vsvision`` is light: heavy modules (OpenCV, PyBullet, matplotlib) load
where they are used.
"""

from ._version import __version__
from .camera import CameraIntrinsics, load_camera
from .control.interaction import interaction_matrix, interaction_matrix_px
from .errors import ConfigError, InputError, SafeStop, VsvisionError

__all__ = [
    "CameraIntrinsics",
    "ConfigError",
    "InputError",
    "SafeStop",
    "VsvisionError",
    "__version__",
    "interaction_matrix",
    "interaction_matrix_px",
    "load_camera",
]
