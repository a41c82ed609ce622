"""Images for a request: encoded (downscaled when huge) and wrapped in a data URL."""

from __future__ import annotations

import base64

import numpy as np


def encode_image(image: np.ndarray, fmt: str = "png", max_side: int = 1024,
                 jpeg_quality: int = 90) -> tuple[bytes, str]:
    """Encode a BGR/gray uint8 image for a data URL; returns (bytes, MIME type).

    Images larger than `max_side` on their long side are downscaled (area interpolation)
    so that a huge frame does not become a huge request. Raises ValueError on arrays
    that are not images.
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {img.dtype}")
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise ValueError(f"image must be H×W or H×W×{{1,3,4}}, got shape {img.shape}")
    if img.shape[0] == 0 or img.shape[1] == 0:
        raise ValueError("image is empty")
    fmt = fmt.lower().lstrip(".")
    if fmt in ("jpg", "jpeg"):
        ext, mime, params = ".jpg", "image/jpeg", [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)]
    elif fmt == "png":
        ext, mime, params = ".png", "image/png", []
    else:
        raise ValueError(f"image format must be png or jpeg, got {fmt!r}")
    if max_side and max(img.shape[:2]) > max_side:
        scale = max_side / max(img.shape[:2])
        size = (max(1, round(img.shape[1] * scale)), max(1, round(img.shape[0] * scale)))
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(ext, np.ascontiguousarray(img), params)
    if not ok:
        raise ValueError(f"could not encode the image as {fmt}")
    return buf.tobytes(), mime


def data_url(data: bytes, mime: str) -> str:
    """A ``data:`` URL carrying `data` in base64."""
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"
