"""vsvision: image-based visual servoing that tracks camera trajectories in image space.

Reproduces Berry, Martinet & Gallice, *Visual feedback in camera motion generation*, on a real
pixel pipeline. ``import vsvision`` is light: heavy modules (OpenCV, PyBullet, matplotlib) load
where they are used.
"""

from .camera import CameraIntrinsics, load_camera
from .control.interaction import interaction_matrix, interaction_matrix_px
from .errors import ConfigError, InputError, SafeStop, VsvisionError

__version__ = "0.1.0"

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
