"""Photometric features, costs and interaction matrices (thesis Eq. 2.21-2.24, 3.2-3.4, 5.1-5.2).

Features of a grey image ``I`` (``(height, width)`` float32, NaN = no data):

* ``luminance``: ``I`` itself (Eq. 2.21);
* ``zn``: zero-mean, **unit standard deviation** luminance ``Ĩ = (I - mean) / std`` over the valid
  pixels (Eq. 5.1): invariant to an affine illumination change ``a I + b``;
* ``gzn``: Gaussian filter of ``sigma`` pixels, then ZN (Eq. 3.2-3.3);
* ``mind`` (beyond the thesis): the *modality independent neighbourhood descriptor* (Heinrich et al.,
  Medical Image Analysis 16(7), 2012) of ``I``: :data:`MIND_CHANNELS` channels per pixel, one per
  neighbour offset ``r`` of the 8-neighbourhood, ``exp(-D(x, x + r) / V(x))`` where ``D`` is the
  Gaussian-weighted (``sigma`` pixels) patch SSD between ``x`` and ``x + r`` and ``V`` its mean over
  the offsets, each pixel's channels then divided by their maximum; the whole ``(C N,)`` vector is
  then zero-mean, unit-std normalised as ZN is, so that its cost is ``2 (1 - ρ)`` too. It describes
  the *shape* of the local structure, not its grey levels: invariant to a local affine change
  ``a(x) I + b(x)`` and to a contrast inversion, which a field changing crop or a lake changing colour
  is, so the cost of two images of one place taken years apart keeps its minimum at the place.
* ``cfog`` (beyond the thesis): *channel features of orientated gradients* (Ye et al., "Fast and
  robust matching for multimodal remote sensing image registration", IEEE TGRS 57(11), 2019):
  :data:`CFOG_CHANNELS` channels per pixel, the magnitude ``|cos θ ∂I/∂u + sin θ ∂I/∂v|`` of the
  gradient along each of as many orientations ``θ`` over 180° (the sign dropped: a contrast
  inversion keeps the channels), Gaussian-smoothed over ``sigma`` pixels and with ``[1, 2, 1] / 4``
  across neighbouring orientations, then each pixel's channels divided by their norm; ZN-normalised
  as ``mind``. It describes where the edges run and which way, not how they look. As a registration
  descriptor across dates it locates a view best of the features here (bench_crossdate's place and
  registration questions, NAIP 2009 against later summers), which is what the
  positioning task's final registration uses it for (:mod:`servonav.servo`); its channels are second
  derivatives of the image for a servo's interaction matrix, which narrows its basin, so it is not
  the servo's feature of choice.

Features are flattened row-major to ``(N,)`` float32 (``(C N,)``, channel-major, for a feature of ``C``
channels), with a boolean mask of the same length; masked entries hold 0 and never take part in a
cost, a mean or a control law. Each channel is an image attached to the scene, so its interaction
matrix is that of a luminance (Eq. 2.24) taken on the channel's own gradients.

**Image mappings** (ViSP 3.7's luminance mappings): a feature may be taken on a *mapping* of the
camera image rather than on the image itself, through a small interface (:class:`ImageMapping`):
``map(I, mask) -> (I', mask')`` gives the image the feature is computed on and ``camera(K) -> K'`` the
intrinsics of that image, so that the photometric interaction matrix of the mapped image follows from
its own gradients (``L_I' = -∇I'ᵀ L_x(K')``, Eq. 2.24). :class:`PyramidLevel` (a Gaussian pyramid
level) is the one mapping used by the coarse-to-fine positioning task (:mod:`servonav.servo`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from .camera import Camera

FEATURES = ("luminance", "zn", "gzn", "mind", "cfog")
MIND_OFFSETS = ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))  # (du, dv) px
MIND_CHANNELS = len(MIND_OFFSETS)
CFOG_CHANNELS = 9  # orientations over 180°


@dataclass(frozen=True)
class FeatureSpec:
    """Which photometric feature, and its Gaussian ``sigma`` (pixels): the filter of ``gzn``, the patch
    weight of ``mind``, the spatial smoothing of ``cfog``."""

    kind: str = "zn"
    sigma: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in FEATURES:
            raise ValueError(f"unknown feature {self.kind!r}; expected one of {', '.join(FEATURES)}")
        if self.uses_sigma and not self.sigma > 0:
            raise ValueError(f"{self.kind} needs sigma > 0, got {self.sigma}")

    @property
    def normalized(self) -> bool:
        return self.kind in ("zn", "gzn", "mind", "cfog")

    @property
    def uses_sigma(self) -> bool:
        """Whether ``sigma`` shapes the feature (``gzn``, ``mind``, ``cfog``)."""
        return self.kind in ("gzn", "mind", "cfog")

    def description(self) -> dict:
        """The feature as a memory manifest describes it (kind, and sigma [px] where it has one)."""
        return {"kind": self.kind, "sigma": self.sigma if self.uses_sigma else None}


def smooth(image: np.ndarray, mask: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian filter that ignores masked pixels (normalized convolution); keeps the mask."""
    filled = np.where(mask, image, 0.0).astype(np.float32)
    if mask.all():
        return cv2.GaussianBlur(filled, (0, 0), sigma), mask
    weight = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma)
    num = cv2.GaussianBlur(filled, (0, 0), sigma)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(mask, num / np.maximum(weight, 1e-6), np.nan).astype(np.float32)
    return out, mask


def preprocess(spec: FeatureSpec, image: np.ndarray, mask: np.ndarray | None = None):
    """The image the feature is taken on (Gaussian-filtered for ``gzn``) and its mask."""
    if mask is None:
        mask = np.isfinite(image)
    if spec.kind == "gzn":
        return smooth(image, mask, spec.sigma)
    return image, mask


def normalize(values: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Zero mean, unit std over ``mask``; returns ``(feature, mean, std)``, masked entries 0."""
    full = bool(mask.all())
    v = values if full else values[mask]  # every value: no gather, the same sums
    if v.size == 0:
        return np.zeros_like(values, dtype=np.float32), 0.0, 0.0
    mean = float(v.mean(dtype=np.float64))
    std = float(v.std(dtype=np.float64))
    if std <= 1e-9:
        return np.zeros(values.shape, dtype=np.float32), mean, std
    if full:
        return ((v - mean) / std).astype(np.float32, copy=False), mean, std
    out = np.zeros(values.shape, dtype=np.float32)
    out[mask] = (v - mean) / std
    return out, mean, std


def _shifted(image: np.ndarray, du: int, dv: int) -> np.ndarray:
    """``out[v, u] = image[v + dv, u + du]``, the edge replicated beyond the image."""
    h, w = image.shape
    pad = max(abs(du), abs(dv))
    p = np.pad(image, pad, mode="edge")
    return p[pad + dv:pad + dv + h, pad + du:pad + du + w]


def mind(image: np.ndarray, mask: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """MIND descriptor (module doc) of a ``(H, W)`` image: ``(C, H, W)`` float32 channels in (0, 1]
    and the ``(H, W)`` bool mask where they are defined (every pixel of the patches valid).

    ``V`` is kept within [1e-3, 1e3] times its mean over the image, so that a flat area (``V`` near 0:
    noise only) does not turn its noise into full-contrast structure. The channels are then smoothed
    by the same Gaussian: their image gradients, of which the interaction matrix is made, hold over a
    wider basin (bench_crossdate's single tasks from a quarter of the view).
    """
    full = bool(mask.all())
    filled = image.astype(np.float32, copy=False) if full else np.where(mask, image, 0.0).astype(np.float32)
    h, w = filled.shape
    # the offsets are one pixel: the edge replicated once
    padded = cv2.copyMakeBorder(filled, 1, 1, 1, 1, cv2.BORDER_REPLICATE)
    d = np.empty((MIND_CHANNELS, h, w), np.float32)
    diff = np.empty((h, w), np.float32)
    for i, (du, dv) in enumerate(MIND_OFFSETS):  # in place: the arithmetic of the textbook form
        np.subtract(filled, padded[1 + dv:1 + dv + h, 1 + du:1 + du + w], out=diff)
        cv2.GaussianBlur(np.multiply(diff, diff, out=diff), (0, 0), sigma, dst=d[i])
    v = d.mean(axis=0)
    valid = mask if full else cv2.erode(
        mask.astype(np.uint8), np.ones((2 * (1 + int(np.ceil(6 * sigma))) + 1,) * 2, np.uint8)).astype(bool)
    ref = float(v.reshape(-1).mean()) if full else (float(v[valid].mean()) if valid.any() else 0.0)
    np.clip(v, 1e-3 * ref + 1e-12, 1e3 * ref + 1e-12, out=v)
    np.subtract(d.min(axis=0), d, out=d)  # -(d - min): IEEE subtraction is antisymmetric
    np.divide(d, v[None], out=d)
    np.exp(d, out=d)  # max over the channels = 1
    out = np.empty_like(d)
    for i in range(MIND_CHANNELS):  # smooth for its gradients
        cv2.GaussianBlur(d[i], (0, 0), sigma, dst=out[i])
    if not full and not valid.all():
        out[:, ~valid] = 0.0
    return out, valid.copy() if full else valid


CFOG_PRESMOOTH = 0.8  # Gaussian σ [px] before the gradients (the image's noise, not its structure)


def cfog(image: np.ndarray, mask: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """CFOG descriptor (module doc) of a ``(H, W)`` image: ``(C, H, W)`` float32 channels, each pixel's
    of unit norm, and the ``(H, W)`` bool mask where they are defined (every pixel of the filters
    valid)."""
    filled = cv2.GaussianBlur(np.where(mask, image, 0.0).astype(np.float32), (0, 0), CFOG_PRESMOOTH)
    gu = cv2.Sobel(filled, cv2.CV_32F, 1, 0, ksize=3)
    gv = cv2.Sobel(filled, cv2.CV_32F, 0, 1, ksize=3)
    theta = np.arange(CFOG_CHANNELS) * (np.pi / CFOG_CHANNELS)
    raw = np.empty((CFOG_CHANNELS,) + gu.shape, np.float32)  # single precision end to end
    tmp = np.empty(gu.shape, np.float32)
    for i, t in enumerate(theta):  # |cos θ gu + sin θ gv|, written in place
        np.multiply(gu, np.float32(np.cos(t)), out=raw[i])
        raw[i] += np.multiply(gv, np.float32(np.sin(t)), out=tmp)
        np.abs(raw[i], out=raw[i])
        cv2.GaussianBlur(raw[i], (0, 0), sigma, dst=raw[i])
    ch = np.empty_like(raw)  # [1, 2, 1] / 4 across orientations; θ wraps at 180°
    np.add(raw[:-2], raw[2:], out=ch[1:-1])
    np.add(raw[-1], raw[1], out=ch[0])
    np.add(raw[-2], raw[0], out=ch[-1])
    ch *= np.float32(0.25)
    ch += np.multiply(raw, np.float32(0.5), out=raw)
    full = bool(mask.all())
    valid = mask.copy()
    if not full:
        k = 2 * (int(np.ceil(3 * sigma)) + int(np.ceil(3 * CFOG_PRESMOOTH)) + 1) + 1
        valid = cv2.erode(mask.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    norm = np.sqrt(np.einsum("chw,chw->hw", ch, ch))
    ref = float(norm.mean(dtype=np.float64)) if full else (float(norm[valid].mean()) if valid.any() else 0.0)
    norm += np.float32(1e-3 * ref + 1e-12)  # a flat area keeps its weak channels weak
    ch /= norm[None]
    if not full:
        ch[:, ~valid] = 0.0
    return ch, valid


def channels(spec: FeatureSpec, image: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``(C, H, W)`` channels a feature is taken on, from the preprocessed ``(H, W)`` image and its
    mask, and their common ``(H, W)`` mask: the image itself (``C = 1``) but for ``mind`` and
    ``cfog``."""
    if spec.kind == "mind":
        return mind(image, mask, spec.sigma)
    if spec.kind == "cfog":
        return cfog(image, mask, spec.sigma)
    return image[None], mask


def feature_channels(spec: FeatureSpec, image: np.ndarray, mask: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The ``(C, H, W)`` channels of an ``(H, W)`` image, preprocessed, not normalised, and their
    common ``(H, W)`` mask."""
    img, m = preprocess(spec, image, mask)
    return channels(spec, img, m)


def _flat(spec: FeatureSpec, image: np.ndarray, mask: np.ndarray | None = None):
    """The ``(C N,)`` channels of an image, not normalised, and their ``(C N,)`` mask."""
    ch, cm = feature_channels(spec, image, mask)
    return ch.reshape(-1), np.tile(cm.reshape(-1), len(ch))


def feature(spec: FeatureSpec, image: np.ndarray, mask: np.ndarray | None = None):
    """Feature vector ``(C N,)`` float32 and mask ``(C N,)`` bool of an image (module docstring)."""
    flat, fm = _flat(spec, image, mask)
    if spec.normalized:
        s, _, _ = normalize(flat, fm)
        return s, fm
    return np.where(fm, flat, 0.0).astype(np.float32), fm


def pixel_cost(e: np.ndarray, n: int) -> float:
    """Per-pixel cost ``e·e / n`` of an error ``e`` ``(N,)`` that is zero off its ``n`` valid pixels
    (feature units squared: grey levels² for luminance, ZN units² for zn and gzn); the cost every
    switching and lost criterion compares. ``n`` < 1 counts as 1."""
    return float(np.dot(e, e)) / max(int(n), 1)


def cost(s: np.ndarray, s_star: np.ndarray, mask: np.ndarray) -> float:
    """Sum of squared differences over ``mask``, divided by the number of pixels (per-pixel SSD).

    With ``luminance`` it is SSD, with ``zn`` ZNSSD and with ``gzn`` GZNSSD (Eq. 2.22, 3.4, 5.2), each
    divided by N so that images of different sizes compare.
    """
    n = int(mask.sum())
    if n == 0:
        return float("inf")
    d = (s - s_star)[mask]
    return float(np.dot(d, d) / n)


def image_cost(spec: FeatureSpec, image: np.ndarray, desired: np.ndarray) -> float:
    """Cost between two images under a feature, over the pixels valid in both."""
    f, m = _flat(spec, image)
    fd, md = _flat(spec, desired)
    both = m & md
    if spec.normalized:  # normalize over the common support so both use the same pixels
        return cost(normalize(f, both)[0], normalize(fd, both)[0], both)
    return cost(np.where(both, f, 0.0), np.where(both, fd, 0.0), both)


# Derivative-of-Gaussian-like 7-tap filter (the one ViSP's vpImageFilter::derivativeFilter uses):
# smoother than a central difference, so the interaction matrix holds over a wider basin.
_DERIVATIVE = np.array([-112, -913, -2047, 0, 2047, 913, 112], dtype=np.float32) / 8418.0


def border_width(shape: tuple[int, int]) -> int:
    """Default image border left out of the features: 1/20 of the smaller side, at least 3 pixels."""
    return max(3, round(min(shape) / 20))


def gradients(
    image: np.ndarray, mask: np.ndarray, border: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image gradients ``dI/du, dI/dv`` (grey levels per pixel) and the mask where they are valid.

    The 7-tap derivative filter above; pixels within 3 of no-data and the image ``border`` (default
    :func:`border_width`) are invalid: pixels there enter and leave the view as the camera moves.
    """
    filled = np.where(mask, image, 0.0).astype(np.float32)
    gu = cv2.filter2D(filled, cv2.CV_32F, _DERIVATIVE[None, :], borderType=cv2.BORDER_REPLICATE)
    gv = cv2.filter2D(filled, cv2.CV_32F, _DERIVATIVE[:, None], borderType=cv2.BORDER_REPLICATE)
    valid = mask.copy()
    if not mask.all():
        valid = cv2.erode(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    b = border_width(mask.shape) if border is None else int(border)
    if b > 0:
        valid[:b, :] = valid[-b:, :] = valid[:, :b] = valid[:, -b:] = False
    return gu, gv, valid


def luminance_interaction(
    camera: Camera, gu: np.ndarray, gv: np.ndarray, inv_depth: np.ndarray | float
) -> np.ndarray:
    """Interaction matrix ``L_I = -∇I^T L_x`` (Eq. 2.24) transposed: ``(6, C N)`` float32, row ``j``
    the derivative of every pixel along twist component ``j`` (vx..wz), channel after channel.

    ``gu, gv`` are pixel gradients, ``(H, W)`` or ``(C, H, W)`` (channels of one image, sharing its
    geometry); ``inv_depth`` is ``1/Z`` per pixel ``(H, W)`` or a constant. Single precision, the
    geometry's six columns factored: ``L_I = fx I_u a + fy I_v b`` with ``a, b`` per pixel.
    """
    x, y = camera.normalized_grid
    iz = np.broadcast_to(np.asarray(inv_depth, dtype=np.float64), x.shape)
    # (a, b) of columns vx..wz; vx has no b, vy no a
    a = np.stack([iz, -x * iz, -x * y, 1.0 + x * x, -y]).reshape(5, -1).astype(np.float32)
    b = np.stack([iz, -y * iz, -(1.0 + y * y), x * y, x]).reshape(5, -1).astype(np.float32)
    n = x.size
    Iu = np.multiply(np.asarray(gu, np.float32).reshape(-1, n), np.float32(camera.fx))
    Iv = np.multiply(np.asarray(gv, np.float32).reshape(-1, n), np.float32(camera.fy))
    LT = np.empty((6,) + Iu.shape, np.float32)
    np.multiply(Iu, a[0], out=LT[0])
    np.multiply(Iv, b[0], out=LT[1])
    tmp = np.empty_like(Iu)
    for j in range(2, 6):
        np.multiply(Iu, a[j - 1], out=LT[j])
        LT[j] += np.multiply(Iv, b[j - 1], out=tmp)
    return LT.reshape(6, -1)


def zn_interaction(LT_I: np.ndarray, s_zn: np.ndarray, mask: np.ndarray, std: float) -> np.ndarray:
    """Exact interaction matrix of the ZN feature from that of the luminance, both transposed
    ``(6, N)`` float32 (:func:`luminance_interaction`), rows zero off ``mask`` (overwrites ``LT_I``).

    With ``Ĩ = (I - μ) / σ``: ``dĨ = (dI - dμ - Ĩ dσ) / σ``, ``dμ = mean(dI)``, ``dσ = mean(Ĩ dI)``
    over the valid pixels, so ``L_Ĩ = (L_I - mean(L_I) - Ĩ mean(Ĩ L_I)) / σ``: the two means in
    double precision, the rows in single.
    """
    if std <= 1e-9:
        return np.zeros_like(LT_I)
    w = mask.astype(np.float64)
    n = float(w.sum())
    weights = np.stack([w, w * s_zn], axis=1)  # the two means of each row as one product (BLAS)
    scale = np.where(mask, np.float32(1.0 / std), np.float32(0.0)).astype(np.float32)
    s = np.asarray(s_zn, np.float32)
    tmp = np.empty(s.shape, np.float32)
    for row in LT_I:
        mean_L, mean_sL = row.astype(np.float64) @ weights / n
        row -= np.float32(mean_L)
        row -= np.multiply(s, np.float32(mean_sL), out=tmp)
        row *= scale
    return LT_I


class ImageMapping(Protocol):
    """A mapping of the camera image on which a feature is taken (module doc).

    ``map(image, mask)`` takes a ``(H, W)`` float32 image (NaN = no data) and its bool mask and returns
    the mapped ``(H', W')`` image and mask; ``camera(camera)`` the intrinsics of the mapped image.
    """

    def map(self, image: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def camera(self, camera: Camera) -> Camera: ...


@dataclass(frozen=True)
class PyramidLevel:
    """Level ``level`` (≥ 1) of a Gaussian pyramid: the image halved ``level`` times by ``cv2.pyrDown``
    (5x5 Gaussian, then every other pixel), so output pixel ``i`` sits on input pixel ``2 i``.

    A mapped pixel is valid only when all the input pixels of its 5x5 kernel were (NaN propagates);
    the camera of level ``l`` is the input camera with ``fx, fy, cx, cy`` divided by ``2**l``.
    """

    level: int

    def __post_init__(self) -> None:
        if self.level < 1:
            raise ValueError(f"a pyramid level is >= 1, got {self.level}")

    def map(self, image: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        full = bool(mask.all())
        out = image.astype(np.float32, copy=False) if full else \
            np.where(mask, image, np.nan).astype(np.float32)
        for _ in range(self.level):
            out = cv2.pyrDown(out)
        return out, (np.ones(out.shape, bool) if full else np.isfinite(out))

    def camera(self, camera: Camera) -> Camera:
        s = 0.5**self.level
        w, h = camera.width, camera.height
        for _ in range(self.level):
            w, h = (w + 1) // 2, (h + 1) // 2
        return Camera(w, h, camera.fx * s, camera.fy * s, camera.cx * s, camera.cy * s)


def pyramid_levels(levels: int, shape: tuple[int, int], min_side: int = 12, first: int = 0
                   ) -> list[PyramidLevel]:
    """The coarse levels of a ``levels``-level pyramid of an image of ``shape`` (coarsest first) whose
    finest level is level ``first`` (0: the image itself).

    The finest level is not included; levels whose smaller side would fall under ``min_side`` pixels
    are dropped (too few pixels inside the border for a feature).
    """
    out = []
    h, w = shape
    for _ in range(first):
        h, w = (h + 1) // 2, (w + 1) // 2
    for lv in range(first + 1, first + max(int(levels), 1)):
        h, w = (h + 1) // 2, (w + 1) // 2
        if min(h, w) < min_side:
            break
        out.append(PyramidLevel(lv))
    return out[::-1]


def finest_level(width: int, max_width: int | None) -> int:
    """The pyramid level a feature is taken on for an image ``width`` pixels wide: 0 (the image
    itself) without ``max_width`` or within it, else the first level at most ``max_width`` wide (each
    level halves the width, rounding up: :class:`PyramidLevel`)."""
    level = 0
    while max_width and width > max_width:
        width, level = (width + 1) // 2, level + 1
    return level
