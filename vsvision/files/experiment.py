"""The experiment file (TOML): world, robot, camera, sensor, timing, start pose, motion and
controller. Validated with pydantic: unknown keys, wrong types, NaN and out-of-range values are
rejected with the file and the dotted key named.

Paths inside a file (``cube``, ``urdf``, ``intrinsics``, ``hand_eye``) are resolved relative to
the file's folder first, then to the embedded ``sim/`` or ``calibration/`` folders.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from ..config import Strict, Vec3, validate
from ..errors import ConfigError
from ..io import read_toml
from .scene import SceneSection

Vec6 = Annotated[list[float], Field(min_length=6, max_length=6)]


class WorldSection(Strict):
    """Where the cube is. ``cube_position_m``: its centre in the world (m); ``cube_rpy_rad``: its
    orientation (URDF roll-pitch-yaw, rad); ``target`` (or its older name ``cube``): the target
    file (``sim/cube.toml``; the simulator renders LED cubes)."""

    cube_position_m: Vec3 = [-0.35, 0.6, 1.0]
    cube_rpy_rad: Vec3 = [-math.pi / 2, 0.0, 0.0]
    cube: str = "cube.toml"
    target: str | None = None

    @property
    def target_file(self) -> str:
        """The target file named (``target``, else ``cube``)."""
        return self.target if self.target is not None else self.cube


class RobotSection(Strict):
    """The robot: ``urdf`` file, ``substeps_per_frame`` integration substeps of the plant,
    and joint velocity limits ``max_prismatic_m_s`` / ``max_revolute_rad_s`` replacing the
    URDF's (0.2 m/s, 0.7 rad/s) when given. The analytic plant applies the same two limits to
    the camera's world-frame linear and camera-frame angular velocity components."""

    urdf: str = "afma6.urdf"
    substeps_per_frame: int = Field(default=8, ge=1, le=1000)
    max_prismatic_m_s: float | None = Field(default=None, gt=0, le=10)
    max_revolute_rad_s: float | None = Field(default=None, gt=0, le=50)


class CameraSection(Strict):
    """The true camera (``intrinsics``: one field's, as ``calibration/camera.toml``) and its
    ``hand_eye`` transform."""

    intrinsics: str = "camera.toml"
    hand_eye: str = "hand_eye.toml"


class SensorSection(Strict):
    """Sensor effects (see :class:`vsvision.plant.sensor.SensorModel`) and the render mode:
    ``fast`` renders the scene only in regions of interest around the LEDs in view."""

    led_peak: float = Field(default=230.0, gt=0)
    cube_grey: float = Field(default=50.0, ge=0)
    read_noise: float = Field(default=1.0, ge=0)
    shot_gain: float = Field(default=0.0, ge=0)
    saturation: float = Field(default=255.0, gt=0)
    bit_depth: Literal[8, 16] = 8
    blur_sigma_px: float = Field(default=0.0, ge=0, le=20)
    bloom_fraction: float = Field(default=0.0, ge=0, le=1)
    bloom_sigma_px: float = Field(default=3.0, gt=0, le=50)
    motion_blur_samples: int = Field(default=1, ge=1, le=64)
    exposure_s: float = Field(default=0.02, gt=0, le=0.04)
    supersample: int = Field(default=8, ge=1, le=64)
    noise_pool: bool = True
    fast: bool = False



class TimingSection(Strict):
    """Timing (README, Conventions): ``frame_period_s`` (40 ms), ``field_offset_s`` between
    the fields of a frame (20 ms), the ``field`` the vision uses, the vision ``latency_s``
    (80 ms), and the experiment's ``duration_s``."""

    frame_period_s: float = Field(default=0.04, gt=0, le=1)
    field_offset_s: float = Field(default=0.02, ge=0, le=1)
    field: Literal["even", "odd", "frame"] = "even"
    latency_s: float = Field(default=0.08, ge=0, le=5)
    duration_s: float = Field(default=10.0, gt=0, le=3600)

    @model_validator(mode="after")
    def _offset_within_frame(self) -> TimingSection:
        if self.field_offset_s >= self.frame_period_s:
            raise ValueError(f"field_offset_s ({self.field_offset_s} s) must be shorter than "
                             f"frame_period_s ({self.frame_period_s} s): both fields of a "
                             f"frame are exposed within it")
        return self


class StartSection(Strict):
    """The start pose: facing side ``face`` upright at ``distance_m`` from it, displaced by
    ``offset_m`` (camera x right, y down, m) from facing the side's centre."""

    face: Literal["front", "right", "back", "left"] = "front"
    distance_m: float = Field(default=0.675, gt=0.05, le=5)
    offset_m: Annotated[list[float], Field(min_length=2, max_length=2)] = [0.0, 0.0]


class ConstantMotion(Strict):
    """A constant camera screw ``screw`` = (vx, vy, vz, ωx, ωy, ωz), m/s and rad/s."""

    type: Literal["constant"]
    screw: Vec6


class HelixMotion(Strict):
    """The paper's helix: ``radius_m`` R, ``angular_frequency_rad_s`` ω of the circular
    translation (not a rotation of the camera), forward speed ``vz_m_s``."""

    type: Literal["helix"]
    radius_m: float = Field(default=0.03, ge=0, le=1)
    angular_frequency_rad_s: float = Field(default=4 * math.pi / 5, ge=0, le=100)
    vz_m_s: float = Field(default=0.02, ge=-1, le=1)


class TranslationSegment(Strict):
    """A translation at ``velocity_m_s`` (camera frame) for ``duration_s``."""

    kind: Literal["translation"]
    velocity_m_s: Vec3
    duration_s: float = Field(gt=0, le=3600)


class RotationSegment(Strict):
    """A rotation at ``omega_rad_s`` about the unit ``axis`` (camera frame) through
    ``point_m`` (camera frame, m; e.g. a cube edge on the optical axis), for ``duration_s``
    (eq. 11)."""

    kind: Literal["rotation"]
    omega_rad_s: float = Field(ge=-10, le=10)
    axis: Vec3 = [0.0, 1.0, 0.0]
    point_m: Vec3 = [0.0, 0.0, 0.675]
    duration_s: float = Field(gt=0, le=3600)


class SequenceMotion(Strict):
    """Segments linked by the sigmoid blend of eq. 9 over ``blend_s`` (τ) around each
    junction."""

    type: Literal["sequence"]
    blend_s: float = Field(default=1.6, ge=0, le=60)
    segments: Annotated[list[Annotated[TranslationSegment | RotationSegment,
                                       Field(discriminator="kind")]], Field(min_length=1)]


Motion = Annotated[ConstantMotion | HelixMotion | SequenceMotion, Field(discriminator="type")]

Ramp = Annotated[list[float], Field(min_length=2, max_length=2)]


class WeightsSection(Strict):
    """Feature weights (``vsvision.control.law.feature_weights``), computed along the
    reference: a C¹ ramp from 0 to 1 as the LED's side turns to face the camera
    (``facing_cos_ramp``: cosines) times one as it moves in from the image border
    (``border_ramp_px``: px from the border); a feature that (re)appears in the measurements
    rises at most ``max_rise_per_s`` (weight per second)."""

    facing_cos_ramp: Ramp = [0.05, 0.6]
    border_ramp_px: Ramp = [4.0, 24.0]
    max_rise_per_s: float = Field(default=2.5, gt=0)


class ControllerSection(Strict):
    """The tracking law (eq. 4).

    ``intrinsics``: the calibration the controller believes (s*, L̂), e.g. ``coarse.toml``.
    Exactly one of ``gain_per_s`` (λ, 1/s) or ``gain_per_sample`` (λ·Δt) — the paper's λ has no unit
    at its 40 ms sampling. ``feed_forward``: the term L̂⁺ ds*/dt, with ``feed_forward_hold`` =
    ``step`` (the rate of the constant screw taking the desired pose from t_k to t_k+1, exact for a
    command held over the step) or ``instant`` (ds*/dt at t_k, eq. 4 read literally: a lag of half a
    step). ``reference_anchor``: s*(t) projects the cube ``model`` at the
    nominal start pose, or the ``first_field`` measured at rest, back-projected at the model
    depths (so that e(0) = 0), or the model mapped by the per-axis ``image_affine`` that takes
    the model's image to the first field (a calibration error is exactly such a map, so the
    reference is what this camera sees along the desired path);
    ``reanchor_entering``: a feature entering the set keeps only the error that the pose error
    seen by the features already used explains, the rest becomes its reference offset (its
    model reference is inconsistent with this camera by as much). ``interaction_at``: L̂ at
    ``reference`` s*(t) (the paper), ``current`` s or their ``mean``. ``depth``: Ẑ from the
    ``reference`` pose, the ``truth`` (simulation only), a ``constant`` ``depth_m`` (default:
    the mean reference depth at t = 0), ``biased`` (reference × (1 + ``depth_bias``)) or
    ``pose`` (the cube's pose fitted to each measured field, SQPnP then Levenberg–Marquardt,
    with the believed intrinsics: the depths the paper wished it had).
    ``max_linear_m_s`` / ``max_angular_rad_s``: command saturation per component.
    ``max_condition``: a safe stop (exit 3) before L̂ gets more ill-conditioned than this;
    ``min_features``: and before the sum of the feature weights falls below this (three
    points are the fewest that fix six axes; the condition number alone jumps at the last
    step of a fading feature) for longer than ``lost_timeout_s`` (meanwhile the reference's
    motion alone is fed forward). A safe stop ramps the velocity to zero over
    ``stop_ramp_s``. LEDs lost for at most ``coast_s`` (and a whole measurement that late) are
    replaced by their prediction from the commanded motion; a feature whose error is more
    than ``outlier_px`` from the others' median error is dropped for the step.
    ``damping``: μ of a damped least-squares L̂⁺ for the error term (px per unit screw; the
    weak directions of four coplanar LEDs have singular values ~10-20), 0: none.
    ``max_image_error_px``: a run whose image error (RMS over the features used) exceeds it at
    any step has diverged (None: no bound); a run also counts as diverged when its error grows
    or oscillates (:func:`vsvision.servo.metrics.divergence`). ``stop_on_divergence``:
    stop it then (the velocity ramped to zero, exit 3), instead of running to the end.
    ``latency_compensation``: ``none`` (the paper), ``aligned`` (compare the measurement with
    s* at its own exposure time), ``kalman`` (a filterpy filter per LED, constant velocity,
    ``kalman_accel_px_s2``, ``kalman_meas_px``) or ``commanded`` (measured points moved by the
    screws commanded since their exposure).
    """

    intrinsics: str = "camera.toml"
    gain_per_s: float | None = Field(default=None, ge=0, le=1000)
    gain_per_sample: float | None = Field(default=None, ge=0, le=2)
    feed_forward: bool = True
    feed_forward_hold: Literal["step", "instant"] = "step"
    reference_anchor: Literal["model", "first_field", "image_affine"] = "image_affine"
    reanchor_entering: bool = False
    interaction_at: Literal["reference", "current", "mean"] = "reference"
    depth: Literal["reference", "truth", "constant", "biased", "pose"] = "reference"
    depth_m: float | None = Field(default=None, gt=0, le=10)
    depth_bias: float = Field(default=0.0, gt=-0.9, le=10)
    max_linear_m_s: float = Field(default=0.2, gt=0, le=10)
    max_angular_rad_s: float = Field(default=0.7, gt=0, le=50)
    max_condition: float = Field(default=1000.0, gt=1)
    min_features: float = Field(default=3.0, ge=0, le=8)
    lost_timeout_s: float = Field(default=0.2, ge=0, le=10)
    stop_ramp_s: float = Field(default=0.4, ge=0, le=10)
    coast_s: float = Field(default=0.2, ge=0, le=10)
    outlier_px: float = Field(default=6.0, gt=0)
    damping: float = Field(default=0.0, ge=0)
    max_image_error_px: float | None = Field(default=50.0, gt=0)
    stop_on_divergence: bool = False
    latency_compensation: Literal["none", "aligned", "kalman", "commanded"] = "none"
    kalman_accel_px_s2: float = Field(default=200.0, gt=0)
    kalman_meas_px: float = Field(default=0.05, gt=0)
    weights: WeightsSection = WeightsSection()

    @model_validator(mode="after")
    def _one_gain(self) -> ControllerSection:
        if (self.gain_per_s is None) == (self.gain_per_sample is None):
            raise ValueError("give exactly one of 'gain_per_s' (1/s) or 'gain_per_sample' "
                             "(per 40 ms step): the paper's lambda has no unit")
        return self

    def gain_1_s(self, dt: float) -> float:
        """λ in 1/s for the sample period ``dt`` s."""
        return self.gain_per_s if self.gain_per_s is not None else self.gain_per_sample / dt


class AnalyticSection(Strict):
    """The analytic plant (``--renderer analytic``): Gaussian centroid noise ``noise_px`` =
    (σu, σv) px per coordinate (defaults: measured on the rendered pipeline, see README), and
    LEDs nearer the border than ``margin_px`` are not measured."""

    noise_px: Annotated[list[float], Field(min_length=2, max_length=2)] = [0.007, 0.007]
    margin_px: float = Field(default=2.0, ge=0, le=100)


class MeasurementSection(Strict):
    """Centroid noise added to every measured point after the measurement (the vision
    pipeline's output on the rendered plant, the projection on the analytic one), the same on
    both plants: ``noise_px`` = (σu, σv), px per coordinate, independent Gaussian, drawn from
    a generator of its own (a child of the run's seed)."""

    noise_px: Annotated[list[float], Field(min_length=2, max_length=2)] = [0.0, 0.0]

    @model_validator(mode="after")
    def _check(self) -> MeasurementSection:
        if min(self.noise_px) < 0 or max(self.noise_px) > 100:
            raise ValueError(f"noise_px {self.noise_px}: each value in [0, 100] px")
        return self

    @property
    def active(self) -> bool:
        """Whether any noise is added."""
        return any(v > 0 for v in self.noise_px)


class FaultsSection(Strict):
    """Fault injection (:mod:`vsvision.plant.faults`): ``dropout`` per LED and field
    (probability), ``occlusion`` = list of ``[led_id, t0_s, t1_s]``, ``spurious`` reflections
    per field (Poisson mean), ``drop_frames`` (probability a field is lost), ``jitter_s``
    (extra latency, uniform in [0, jitter_s]), ``freeze`` = ``[t0_s, t1_s]`` (the image
    frozen), ``noise_burst`` = ``[t0_s, t1_s, factor]`` (the sensor noise multiplied)."""

    dropout: float = Field(default=0.0, ge=0, le=1)
    occlusion: list[Annotated[list[float], Field(min_length=3, max_length=3)]] = []
    spurious: float = Field(default=0.0, ge=0, le=100)
    drop_frames: float = Field(default=0.0, ge=0, le=1)
    jitter_s: float = Field(default=0.0, ge=0, le=1)
    freeze: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None
    noise_burst: Annotated[list[float], Field(min_length=3, max_length=3)] | None = None

    @model_validator(mode="after")
    def _check(self) -> FaultsSection:
        for led, t0, t1 in self.occlusion:
            if led != int(led) or not 0 <= led < 8 or not t0 <= t1:
                raise ValueError(f"occlusion [{led}, {t0}, {t1}]: an LED id 0-7 and t0 <= t1")
        for name, iv in (("freeze", self.freeze), ("noise_burst", self.noise_burst)):
            if iv is not None and not iv[0] <= iv[1]:
                raise ValueError(f"{name}: t0 must not exceed t1")
        if self.noise_burst is not None and self.noise_burst[2] < 0:
            raise ValueError("noise_burst: the factor must be >= 0")
        return self

    @property
    def active(self) -> bool:
        """Whether any fault is injected."""
        return bool(self.dropout or self.occlusion or self.spurious or self.drop_frames
                    or self.jitter_s or self.freeze or self.noise_burst)


class RunInfo(Strict):
    """Written by ``vsvision run`` into the ``config.toml`` it leaves (ignored when read back):
    the package ``version``, ``renderer``, ``seed``, the ``source`` file and the gain in both
    units."""

    version: str = ""
    renderer: str = ""
    seed: int = 0
    source: str = ""
    gain_per_s_used: float | None = None
    gain_per_sample_used: float | None = None


class ExperimentConfig(Strict):
    """One experiment file."""

    name: str = "experiment"
    description: str = ""
    world: WorldSection = WorldSection()
    robot: RobotSection = RobotSection()
    camera: CameraSection = CameraSection()
    sensor: SensorSection = SensorSection()
    timing: TimingSection = TimingSection()
    start: StartSection = StartSection()
    motion: Motion
    controller: ControllerSection | None = None
    analytic: AnalyticSection = AnalyticSection()
    measurement: MeasurementSection = MeasurementSection()
    faults: FaultsSection = FaultsSection()
    scene: SceneSection = SceneSection()
    run: RunInfo | None = None


def resolve(name: str, base: Path | None, embedded: str) -> Path:
    """A file named in an experiment: relative to ``base``, else in the embedded folder."""
    from ..resources import resource_dir

    p = Path(name).expanduser()
    if p.is_absolute():
        cand = [p]
    else:
        cand = ([base / p] if base is not None else []) + [resource_dir(embedded) / p]
    for c in cand:
        if c.is_file():
            return c
    raise ConfigError(f"file '{name}' not found (looked in {', '.join(str(c) for c in cand)})")


def experiment_path(name_or_path: str) -> Path:
    """An experiment named (``helix``) or given by path."""
    from ..resources import resource_dir

    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.suffix == ".toml" or "/" in name_or_path or "\\" in name_or_path:
        raise ConfigError(f"{p}: experiment file not found")
    # a bare name is an embedded experiment (even if a folder of that name is here)
    cand = resource_dir("sim") / f"{name_or_path}.toml"
    if cand.is_file():
        return cand
    known = sorted(q.stem for q in resource_dir("sim").glob("*.toml") if q.stem != "cube")
    raise ConfigError(f"unknown experiment '{name_or_path}' (known: {', '.join(known)}, "
                      f"or a path to a .toml file)")


class _Unset:
    """The value of an override that removes its key (``--unset KEY``)."""

    def __repr__(self) -> str:
        return "UNSET"


#: An override value that removes the key from the file (its default applies).
UNSET = _Unset()


def _override_text(key: str, value) -> str:
    return f"--unset {key}" if value is UNSET else f"--set {key}={value!r}"


def load_experiment(name_or_path: str, overrides: dict | None = None) -> tuple[
        ExperimentConfig, Path]:
    """Read and validate an experiment; ``overrides`` maps dotted keys to values
    (:data:`UNSET` removes the key). An error that an override causes names the override."""
    import re

    path = experiment_path(name_or_path)
    data = read_toml(path)
    for key, value in (overrides or {}).items():
        node = data
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(f"{_override_text(key, value)}: not a dotted key")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{_override_text(key, value)}: '{part}' is not a table")
        if value is UNSET:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    try:
        return validate(ExperimentConfig, data, str(path)), path
    except ConfigError as exc:
        if not overrides:
            raise
        try:
            validate(ExperimentConfig, read_toml(path), str(path))
        except ConfigError:
            raise exc from None                       # the file itself is at fault
        # the file is valid: an override made it invalid; name the one(s) at the key
        m = re.search(r"key '([^']+)'", str(exc))
        loc = m.group(1) if m else ""
        near = [k for k in overrides if loc and (k == loc or k.startswith(loc + ".")
                                                 or loc.startswith(k + "."))] or list(overrides)
        what = str(exc)[len(str(path)) + 2:]
        raise ConfigError(f"{', '.join(_override_text(k, overrides[k]) for k in near)}: "
                          f"{what}") from None
