"""Models of a real RGB-D camera's measurement errors, applied to the ideal
images the renderer draws (``systems.rgbd_sensor_model.RgbdSensorModel`` is
the Drake system; these are its plain functions and settings).

Depth, after an Intel RealSense D435 (active stereo):
- noise growing with the square of the range, as stereo gives it:
  RMS(z) = z^2 * subpixel / (focal * baseline) (A. Grunnet-Jepsen et al.,
  "Best-Known-Methods for Tuning Intel RealSense D400 Depth Cameras for Best
  Performance", Intel white paper, rev. 1.9, 2019, section 4). With the
  D435's 50 mm baseline, its 848 x 480 depth mode (focal 447 px: 87 deg
  horizontal field) and the paper's typical subpixel 0.08, that is 3.6 mm
  at 1 m and 14 mm (0.7 %) at 2 m. The datasheet's bound, "< 2 % at 2 m"
  (Intel RealSense D400 Series Product Family Datasheet, depth accuracy),
  is subpixel 0.22: severity 2.8 of the ``depth_noise`` axis. Half of the
  variance is spatially correlated over ``correlation_px`` (the stereo
  matching window);
- quantisation to ``quantization_m`` (1 mm: the D435's z16 unit);
- invalid pixels (0) at depth discontinuities (occlusion shadows), on
  surfaces seen at a grazing angle and on dark (low-texture, low-return)
  surfaces, and a few at random;
- flying pixels: edge pixels with a depth between the near and the far side;
- a misregistration of depth against colour by a fixed image shift.

Colour: an exposure gain and a white balance (per trial), sensor noise (read
noise and shot noise), and motion blur of the robot's pixels while the arm
moves (the camera is fixed; the arm is the only thing moving fast).

Everything random is drawn from ``seed`` and the image's time stamp: the same
trial renders the same measured images.
"""

import dataclasses as dc

import numpy as np
from scipy import ndimage


@dc.dataclass
class DepthNoiseConfig:
    """A D435-like depth error model (see the module's sources)."""

    subpixel: float = 0.08
    """Stereo matching's RMS disparity error, px (the white paper's typical 0.08)."""
    baseline_m: float = 0.050
    """Stereo baseline, m (D435: 50 mm)."""
    focal_px: float = 447.0
    """Focal length of the depth imagers, px (D435 at 848 x 480)."""
    correlation_px: float = 2.0
    """Spatial correlation (Gaussian sigma, px) of half of the noise's variance."""
    quantization_m: float = 0.001
    """Depth unit, m (0: none)."""
    edge_jump_m: float = 0.02
    """A pixel whose 3x3 neighbourhood spans more depth than this is on an edge, m."""
    edge_invalid_probability: float = 0.5
    """Chance that an edge pixel reads 0 (no depth)."""
    flying_pixel_probability: float = 0.2
    """Chance that an edge pixel reads a depth between its near and far sides."""
    grazing_angle_deg: float = 75.0
    """A surface seen more obliquely than this (normal against the ray) ..."""
    grazing_invalid_probability: float = 0.5
    """... reads 0 with this chance."""
    dark_luminance: float = 0.06
    """A pixel darker than this (linear luminance, 0-1) ..."""
    dark_invalid_probability: float = 0.5
    """... reads 0 with this chance."""
    dropout_probability: float = 0.002
    """Chance that any pixel reads 0."""
    shift_px: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    """Misregistration: the depth image shifted by (du, dv) px against colour."""


@dc.dataclass
class ColourNoiseConfig:
    """Colour measurement errors."""

    gain: list[float] = dc.field(default_factory=lambda: [1.0, 1.0, 1.0])
    """Exposure times white balance: the per-channel (r, g, b) gain."""
    read_noise: float = 0.006
    """Standard deviation of the read noise (intensity 0-1)."""
    shot_noise: float = 0.0004
    """Shot noise: variance per unit intensity (intensity 0-1)."""
    exposure_s: float = 0.015
    """Exposure time: the robot's pixels are blurred by its motion over it, s."""


@dc.dataclass
class SensorModelConfig:
    """What stands between one camera's renderer and the images it outputs."""

    seed: int = 0
    """The noise's seed (a trial's seed)."""
    depth: DepthNoiseConfig | None = None
    """None: the ideal depth image."""
    colour: ColourNoiseConfig | None = None
    """None: the ideal colour image."""


def noise_rng(seed: int, time_s: float) -> np.random.Generator:
    """The random stream of the image taken at ``time_s`` (s) by a camera with ``seed``."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(round(time_s * 1e4))])


def depth_sigma(z: np.ndarray, config: DepthNoiseConfig) -> np.ndarray:
    """Standard deviation (m) of the depth noise at range ``z`` (m)."""
    return np.asarray(z) ** 2 * config.subpixel / (config.focal_px * config.baseline_m)


def _correlated_unit_noise(rng, shape, sigma_px: float) -> np.ndarray:
    """Gaussian noise of unit variance, correlated over ``sigma_px`` px."""
    white = rng.standard_normal(shape)
    if sigma_px <= 0:
        return white
    # A Gaussian filter of white noise has variance 1 / (4 pi sigma^2).
    return ndimage.gaussian_filter(white, sigma_px) * np.sqrt(4.0 * np.pi) * sigma_px


def _shift(image: np.ndarray, shift_px) -> np.ndarray:
    du, dv = (int(round(s)) for s in shift_px)
    if du == 0 and dv == 0:
        return image
    return ndimage.shift(image, (dv, du), order=0, mode="constant", cval=0.0)


def grazing_mask(z: np.ndarray, K: np.ndarray, angle_deg: float) -> np.ndarray:
    """Pixels whose surface (normal from the depth image's gradient) is seen
    at more than ``angle_deg`` from its normal."""
    h, w = z.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    p = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    du = np.gradient(p, axis=1)
    dv = np.gradient(p, axis=0)
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1) * np.linalg.norm(p, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(np.sum(n * p, axis=-1)) / norm
    return np.nan_to_num(cos, nan=1.0) < np.cos(np.radians(angle_deg))


def measure_depth(depth: np.ndarray, luminance: np.ndarray, K: np.ndarray,
                  config: DepthNoiseConfig, rng: np.random.Generator) -> np.ndarray:
    """The measured depth image (m, 0 where invalid) of the ideal ``depth``
    (m; 0 or inf where the renderer has none), given the colour image's
    ``luminance`` (0-1, same size) and the intrinsics ``K`` (px)."""
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float64)
    z = _shift(z, config.shift_px)
    valid = z > 0
    near = ndimage.minimum_filter(np.where(valid, z, np.inf), size=3)
    far = ndimage.maximum_filter(z, size=3)
    edge = valid & (far - near > config.edge_jump_m)
    draw = rng.random(z.shape)
    flying = edge & (draw < config.flying_pixel_probability)
    invalid = edge & ~flying & (draw < config.flying_pixel_probability
                                + config.edge_invalid_probability)
    out = z.copy()
    mix = rng.random(z.shape)
    out[flying] = near[flying] + mix[flying] * (far[flying] - near[flying])
    noise = np.sqrt(0.5) * rng.standard_normal(z.shape) + np.sqrt(0.5) * _correlated_unit_noise(
        rng, z.shape, config.correlation_px)
    out = out + depth_sigma(out, config) * noise
    invalid |= grazing_mask(z, K, config.grazing_angle_deg) & \
        (rng.random(z.shape) < config.grazing_invalid_probability)
    invalid |= (_shift(luminance, config.shift_px) < config.dark_luminance) & \
        (rng.random(z.shape) < config.dark_invalid_probability)
    invalid |= rng.random(z.shape) < config.dropout_probability
    if config.quantization_m > 0:
        out = np.round(out / config.quantization_m) * config.quantization_m
    out[~valid | invalid | (out <= 0)] = 0.0
    return out.astype(np.float32)


def measure_colour(rgb: np.ndarray, config: ColourNoiseConfig, rng: np.random.Generator,
                   blur_mask: np.ndarray | None = None, blur_px: float = 0.0) -> np.ndarray:
    """The measured colour image (uint8, H x W x 3) of the ideal ``rgb``
    (uint8): gain, motion blur of ``blur_mask``'s pixels over ``blur_px`` px
    (horizontal), then read and shot noise."""
    image = rgb.astype(np.float64) / 255.0
    if blur_mask is not None and blur_px >= 1.5 and blur_mask.any():
        blurred = ndimage.uniform_filter1d(image, size=int(round(blur_px)), axis=1)
        region = ndimage.binary_dilation(blur_mask, iterations=int(np.ceil(blur_px / 2)))
        image[region] = blurred[region]
    image = image * np.asarray(config.gain, float)[None, None, :]
    sigma = np.sqrt(config.read_noise ** 2 + config.shot_noise * np.clip(image, 0, None))
    image = image + sigma * rng.standard_normal(image.shape)
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Linear-ish luminance (0-1) of a uint8 RGB image (Rec. 709 weights)."""
    return (rgb[..., :3].astype(np.float64) / 255.0) @ np.array([0.2126, 0.7152, 0.0722])
