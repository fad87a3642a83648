"""Photometric augmentation ultralytics lacks without albumentations: a little Gaussian blur (focus,
motion) and sensor noise (dim light, a small sensor), for fine-tuning on a real camera's frames.

Both change pixel values only, never geometry, so boxes, polygons and masks stay as they are.
"""

from __future__ import annotations

import random

import cv2
import numpy as np

# Kept small on purpose: the start and end areas are ~5x14 px in a 640x360 frame, so a blur wider
# than 5 px or noise much above 8 grey levels would wipe out the marks the model has to find.
BLUR_KERNELS = (3, 5)
NOISE_SIGMA_MAX = 8.0  # grey levels (of 255)


class BlurNoise:
    """With probability ``blur``, a Gaussian blur with a 3x3 or 5x5 kernel; then, with probability
    ``noise``, zero-mean Gaussian noise of sigma uniform in [1, NOISE_SIGMA_MAX] grey levels.
    Works on ``labels["img"]`` (H x W x C uint8, as ultralytics' transforms pass it)."""

    def __init__(self, blur: float = 0.0, noise: float = 0.0):
        for name, p in (("blur", blur), ("noise", noise)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
        self.blur = float(blur)
        self.noise = float(noise)

    def __call__(self, labels: dict) -> dict:
        img = labels["img"]
        if self.blur and random.random() < self.blur:
            k = random.choice(BLUR_KERNELS)
            img = cv2.GaussianBlur(img, (k, k), 0)
        if self.noise and random.random() < self.noise:
            sigma = random.uniform(1.0, NOISE_SIGMA_MAX)
            img = np.clip(img.astype(np.float32) + np.random.normal(0.0, sigma, img.shape), 0, 255).astype(np.uint8)
        labels["img"] = np.ascontiguousarray(img)
        return labels

    def __repr__(self) -> str:
        return f"BlurNoise(blur={self.blur}, noise={self.noise})"


def add_blur_noise(transforms, blur: float, noise: float) -> None:
    """Put BlurNoise into an ultralytics ``Compose`` just before its last step (``Format``, which
    turns the image into a tensor), replacing one already there; nothing when both are 0."""
    steps = transforms.transforms
    steps[:] = [t for t in steps if not isinstance(t, BlurNoise)]
    if blur or noise:
        transforms.insert(max(len(steps) - 1, 0), BlurNoise(blur, noise))
