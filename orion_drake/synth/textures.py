"""Procedural textures (wood, planks, tiles, speckle, grass, carpet) as RGB
arrays, seeded, for the synthetic scenes. Written to PNG for the renderer."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def value_noise(rng: np.random.Generator, size: int, octaves=(4, 16, 64),
                weights=(0.6, 0.3, 0.1)) -> np.ndarray:
    """Smooth noise in [0, 1], (size, size): random grids upsampled and summed."""
    out = np.zeros((size, size), np.float32)
    for cells, w in zip(octaves, weights):
        grid = rng.random((cells, cells)).astype(np.float32)
        out += w * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
    out -= out.min()
    return out / max(float(out.max()), 1e-6)


def _colourise(t: np.ndarray, dark, light) -> np.ndarray:
    dark = np.asarray(dark, np.float32)
    light = np.asarray(light, np.float32)
    img = dark[None, None, :] + t[..., None] * (light - dark)[None, None, :]
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def wood(rng, size=1024, dark=(0.45, 0.30, 0.17), light=(0.72, 0.55, 0.36), rings=60.0):
    """Wood grain: fine stretched rings, gently distorted, with fibres."""
    y = np.linspace(0, 1, size, dtype=np.float32)[:, None]
    x = np.linspace(0, 1, size, dtype=np.float32)[None, :]
    n = value_noise(rng, size, octaves=(2, 6), weights=(0.7, 0.3))
    t = 0.5 + 0.5 * np.sin(2 * np.pi * (rings * y + 1.2 * n + 0.15 * x))
    fibres = cv2.resize(rng.random((size, 16)).astype(np.float32), (size, size),
                        interpolation=cv2.INTER_LINEAR)
    t = 0.6 * t ** 2 + 0.25 * fibres + 0.15 * value_noise(rng, size, octaves=(64, 256), weights=(0.5, 0.5))
    return _colourise(t, dark, light)


def planks(rng, size=512, dark=(0.30, 0.24, 0.18), light=(0.55, 0.46, 0.36), count=6):
    """Weathered planks with dark gaps."""
    img = wood(rng, size, dark, light, rings=30.0).astype(np.float32)
    width = size // count
    for k in range(1, count):
        img[k * width - 3:k * width + 3, :] *= 0.35
    tone = 0.85 + 0.3 * rng.random(count)
    for k in range(count):
        img[k * width:(k + 1) * width] *= tone[k]
    return np.clip(img, 0, 255).astype(np.uint8)


def tiles(rng, size=512, base=(0.92, 0.92, 0.90), grout=(0.55, 0.55, 0.52), n=8):
    """Square tiles with grout lines and slight per-tile tone."""
    t = np.ones((size, size), np.float32)
    cell = size // n
    tone = 0.93 + 0.07 * rng.random((n, n)).astype(np.float32)
    t *= np.kron(tone, np.ones((cell, cell), np.float32))[:size, :size]
    img = _colourise(t, np.zeros(3), base).astype(np.float32)
    for k in range(n + 1):
        img[max(0, k * cell - 2):k * cell + 2, :] = np.asarray(grout) * 255
        img[:, max(0, k * cell - 2):k * cell + 2] = np.asarray(grout) * 255
    return img.astype(np.uint8)


def speckle(rng, size=512, dark=(0.45, 0.46, 0.48), light=(0.62, 0.63, 0.66)):
    """Laminate with fine speckle."""
    t = 0.5 * value_noise(rng, size, octaves=(8, 64, 256), weights=(0.2, 0.3, 0.5))
    t += 0.5 * (rng.random((size, size)) > 0.97)
    return _colourise(np.clip(t, 0, 1), dark, light)


def grass(rng, size=512):
    t = value_noise(rng, size, octaves=(6, 48, 256), weights=(0.4, 0.3, 0.3))
    return _colourise(t, (0.16, 0.32, 0.08), (0.42, 0.62, 0.20))


def carpet(rng, size=512, dark=(0.22, 0.24, 0.32), light=(0.34, 0.36, 0.46)):
    t = value_noise(rng, size, octaves=(128, 256), weights=(0.5, 0.5))
    return _colourise(t, dark, light)


def plaster(rng, size=512, dark=(0.80, 0.78, 0.72), light=(0.93, 0.91, 0.86)):
    t = value_noise(rng, size, octaves=(4, 32, 128), weights=(0.5, 0.3, 0.2))
    return _colourise(t, dark, light)


TEXTURES = {"wood": wood, "planks": planks, "tiles": tiles, "speckle": speckle,
            "grass": grass, "carpet": carpet, "plaster": plaster}


def write_texture(folder: Path, name: str, kind: str, rng: np.random.Generator, **kwargs) -> Path:
    """Renders texture ``kind`` and writes it as ``folder/name.png``."""
    image = TEXTURES[kind](rng, **kwargs)
    path = Path(folder) / f"{name}.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return path
