"""Global registration for the bootstrap of a positioning task (beyond the thesis).

When a task starts far from its target (outside the photometric basin), one registration of the
current image against the desired one gives the in-plane similarity between them — translation by
an exhaustive search of the servo's own feature correlation (:func:`feature_search`), yaw and scale
among hypotheses scored the same way (the log-polar, Fourier–Mellin, estimate from the amplitude
spectra, and a grid) — which, for a camera above a plane, is a camera displacement: one twist that
brings the robot near the target, where the servo takes over. :func:`bootstrap` gates it: it is
applied only when the correlation peak is significant, the registered images agree better than the
unregistered ones (where yaw and scale were estimated), and the displacement is within what the plan
expects; the decision is always returned. :func:`phase_correlation` is the log-polar step's shift estimator.

Images are ``(height, width)`` float32 grey levels, NaN = no data. Pixel shifts ``(du, dv)`` are
such that ``moving(p) ≈ reference(p - (du, dv))`` (the content moved by ``(du, dv)``).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace

import cv2
import numpy as np
import scipy.fft as sfft

from .camera import Camera
from .features import FeatureSpec, feature_channels, image_cost
from .geometry import homogeneous, rotation_from_thetau, skew


@dataclass(frozen=True)
class PhaseCorrelation:
    """Result of :func:`phase_correlation` or :func:`feature_search`: ``shift`` (du, dv) pixels, the
    peak-to-sidelobe ratio ``psr`` (a z-score of the peak over the rest of the correlation surface)
    and the ``peak`` value."""

    shift: tuple[float, float]
    psr: float
    peak: float
    here: float = float("nan")  # feature_search: the correlation at zero shift (NaN: not measured)
    spread: float = float("nan")  # feature_search: the standard deviation of the correlation surface

    @property
    def gap(self) -> float:
        """How much higher the peak is than the correlation at zero shift, in standard deviations of
        the surface (:func:`feature_search`; NaN where either was not measured)."""
        return (self.peak - self.here) / self.spread if self.spread > 0 else float("nan")


def _prepare(image: np.ndarray, window: np.ndarray) -> np.ndarray:
    valid = np.isfinite(image)
    fill = float(image[valid].mean()) if valid.any() else 0.0
    a = np.where(valid, image, fill).astype(np.float64)
    return (a - fill) * window


def phase_correlation(
    reference: np.ndarray, moving: np.ndarray, bandwidth: float = 0.5
) -> PhaseCorrelation:
    """Translation between two images by phase correlation, with a significance measure.

    Parameters
    ----------
    reference, moving : (H, W) float arrays
        Grey images of the same shape; NaN pixels (no data) are filled with the mean.
    bandwidth : float, optional
        Standard deviation of the Gaussian low-pass applied to the normalised cross-power spectrum,
        as a fraction of the Nyquist frequency (``1`` = no real attenuation).

    Returns
    -------
    PhaseCorrelation
        ``shift = (du, dv)`` in pixels (sub-pixel by a parabola through the peak and its neighbours)
        with ``moving(p) ≈ reference(p - shift)``, within half the image size; ``psr``, the peak minus
        the mean of the surface outside a window around the peak, over its standard deviation.

    Notes
    -----
    Hanning-windowed images, cross-power spectrum normalised to unit amplitude (phase only), as
    ``cv2.phaseCorrelate`` and ``skimage.registration.phase_cross_correlation`` do; the phase
    normalisation makes the peak insensitive to illumination and contrast changes between dates, but
    weights every frequency equally, so fine detail that changed between the images (or that the
    sensor never resolved) adds noise: the low-pass keeps the frequencies that persist. The whole
    surface is computed here (those functions return only the peak) so that the peak-to-sidelobe
    ratio, a detection statistic that does not depend on the image content, can gate the result.
    A shift of more than half the image wraps around.

    References
    ----------
    .. [1] Kuglin, C. D. and Hines, D. C., "The phase correlation image alignment method", Proc.
           IEEE Int. Conf. Cybernetics and Society, 1975.
    .. [2] Bolme, D. S. et al., "Visual object tracking using adaptive correlation filters", CVPR
           2010 (the peak-to-sidelobe ratio).
    """
    reference = np.asarray(reference, dtype=np.float64)
    moving = np.asarray(moving, dtype=np.float64)
    if reference.shape != moving.shape or reference.ndim != 2:
        raise ValueError(f"need two 2-D images of one shape, got {reference.shape} and {moving.shape}")
    if not bandwidth > 0:
        raise ValueError(f"bandwidth must be positive, got {bandwidth}")
    h, w = reference.shape
    window = cv2.createHanningWindow((w, h), cv2.CV_64F)
    cross = np.conj(np.fft.rfft2(_prepare(reference, window))) * np.fft.rfft2(_prepare(moving, window))
    cross /= np.maximum(np.abs(cross), 1e-12)
    f0 = 0.5 * bandwidth
    fy, fx = np.fft.fftfreq(h)[:, None], np.fft.rfftfreq(w)[None, :]
    cross *= np.exp(-0.5 * (fx * fx + fy * fy) / (f0 * f0))
    surface = np.fft.irfft2(cross, s=(h, w))
    iy, ix = np.unravel_index(int(np.argmax(surface)), surface.shape)
    peak = float(surface[iy, ix])
    # Peak-to-sidelobe ratio outside ±4 standard deviations of the low-passed peak.
    rad = max(2, int(np.ceil(4.0 / (2.0 * np.pi * f0))))
    centred = np.roll(surface, (h // 2 - iy, w // 2 - ix), axis=(0, 1))
    keep = np.ones(centred.shape, bool)
    keep[max(0, h // 2 - rad):h // 2 + rad + 1, max(0, w // 2 - rad):w // 2 + rad + 1] = False
    side = centred[keep]
    psr = float((peak - side.mean()) / max(side.std(), 1e-12)) if side.size > 1 else 0.0

    sx = _vertex(surface[iy, (ix - 1) % w], peak, surface[iy, (ix + 1) % w])
    sy = _vertex(surface[(iy - 1) % h, ix], peak, surface[(iy + 1) % h, ix])
    du = (ix if ix <= w // 2 else ix - w) + sx
    dv = (iy if iy <= h // 2 else iy - h) + sy
    return PhaseCorrelation((float(du), float(dv)), psr, peak)


def _vertex(a: float, b: float, c: float) -> float:
    """Offset (-0.5..0.5) of the vertex of the parabola through three samples around a peak ``b``."""
    d = a - 2.0 * b + c
    return float(np.clip(0.5 * (a - c) / d, -0.5, 0.5)) if abs(d) > 1e-12 else 0.0


@dataclass(frozen=True)
class _Spectra:
    """What :func:`feature_search` and :func:`_refine` need of one image, each part made once, when
    first asked for: the zero-padded spectra of each channel of its feature (one single-precision
    batch: :data:`SPECTRA_DTYPE`) and its statistics: the channels' sum and their squares' sum. Where
    its feature's mask is full (every pixel valid: a view inside the map), the statistics of every
    shift's overlap are box sums of their integral images (exact, double precision, no transform),
    and the channels are padded only as far as a shift whose overlap can reach :data:`MIN_OVERLAP`
    (:func:`_full_pad`); else the spectra of the mask and of both sums too, padded to twice the
    image. A local search (:func:`_refine`) reads the channels themselves, no transform."""

    shape: tuple[int, int]  # the image's (H, W)
    valid: float  # valid pixels
    pad: tuple[int, int]  # the whole search's transform size
    centred: np.ndarray  # (channels, H, W): what was transformed (another size on demand)
    sums: np.ndarray  # (2, H, W) float64: the channels' sum and their squares' sum per pixel
    mask: np.ndarray  # (H, W) bool
    full: bool  # every pixel valid
    _more: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def variance(self) -> float:
        """The channels' variance per valid sample (they are centred on their pooled mean)."""
        hit = self._more.get("variance")
        if hit is None:
            n = len(self.centred) * self.valid
            hit = self._more["variance"] = float(self.sums[1][self.mask].sum()) / n if n else 0.0
        return hit

    def channels_at(self, pad: tuple[int, int]) -> np.ndarray:
        """The channels' spectra at the transform size ``pad``: (channels, pad[0], pad[1] // 2 + 1)
        complex."""
        hit = self._more.get(pad)
        if hit is None:
            hit = self._more[pad] = _transform(self.centred, pad)
        return hit

    def stat_spectra(self) -> np.ndarray:
        """(3, 2H, W + 1) complex: the spectra of the mask, the sum and the sum of squares."""
        hit = self._more.get("stats")
        if hit is None:
            planes = np.stack([self.mask, *self.sums]).astype(self.centred.dtype)
            hit = self._more["stats"] = _transform(planes, (2 * self.shape[0], 2 * self.shape[1]))
        return hit

    def row_sums(self) -> np.ndarray:
        """(2, H, W + 1) float64: the two sums' running totals along each row (a full mask), from which
        a rectangle's sums are one subtraction per row (:func:`_box`)."""
        hit = self._more.get("rows")
        if hit is None:
            h, w = self.shape
            hit = np.zeros((2, h, w + 1))
            np.cumsum(self.sums, axis=2, out=hit[:, :, 1:])
            self._more["rows"] = hit
        return hit

    def integrals(self) -> np.ndarray:
        """(2, H + 1, W + 1) float64: the integral images of the two sums (a full mask)."""
        hit = self._more.get("integrals")
        if hit is None:
            h, w = self.shape
            hit = np.zeros((2, h + 1, w + 1))
            np.cumsum(np.cumsum(self.sums, axis=1), axis=2, out=hit[:, 1:, 1:])
            self._more["integrals"] = hit
        return hit


def _transform(planes: np.ndarray, pad: tuple[int, int]) -> np.ndarray:
    """The 2-D real spectra of ``planes`` (..., H, W) zero-padded to ``pad``: rows, then columns,
    so the padding's zero rows are never transformed (the same values as a transform of the padded
    array)."""
    rows = sfft.rfft(planes, n=pad[1], axis=-1)
    return sfft.fft(rows, n=pad[0], axis=-2, overwrite_x=True)


def _full_pad(h: int, w: int) -> tuple[int, int]:
    """The transform size for two full views of ``(h, w)``: unaliased up to the largest shift whose
    overlap can reach :data:`MIN_OVERLAP` (``(1 − MIN_OVERLAP)`` of a side: 1.4 times the image
    instead of twice, half the pixels); twice the image where that is not smaller."""
    out = []
    for n, real in ((h, False), (w, True)):
        p = sfft.next_fast_len(n + int(np.floor((1.0 - MIN_OVERLAP) * n)) + 1, real=real)
        out.append(p if p < 2 * n - 1 else 2 * n)
    return out[0], out[1]


# The correlations run in single precision (scipy.fft, one batched transform per image and one per
# search: the transforms about twice as fast as numpy's double-precision ones, bench_registration):
# their sums reach ~1e4 feature units per pixel and a float32 transform's error is ~1e-7 of the
# energy, so ρ moves by ~1e-6, far below what the gates read (psr to 0.1, the peak to a hundredth of
# a pixel); the normalisation is in double.
SPECTRA_DTYPE = np.float32
MIN_OVERLAP = 0.6  # feature_search's default: least shared fraction of the smaller valid area
FLAT_OVERLAP = 1e-3  # a shift whose overlap varies less than this fraction of its view is not scored


def _spectra(spec: FeatureSpec, image: np.ndarray, dtype: type = SPECTRA_DTYPE) -> _Spectra:
    image = np.asarray(image, dtype=np.float32)
    if image.ndim != 2:
        raise ValueError(f"need a 2-D image, got shape {image.shape}")
    mask = np.isfinite(image)
    whole = bool(mask.all())
    ch, cm = feature_channels(spec, image.copy() if whole else np.where(mask, image, 0.0).astype(np.float32),
                              mask)
    # centred on its pooled mean (ρ over any overlap does not change; the transforms then carry the
    # variations, not a large constant that single precision would have to cancel)
    full = bool(cm.all())
    mean = float(ch.reshape(len(ch), -1).mean()) if full else float(ch[:, cm].mean()) if cm.any() else 0.0
    centred = ch - mean if full else np.where(cm, ch - mean, 0.0)
    sums = np.empty((2,) + centred.shape[1:])  # in double, as the box sums read them
    centred.sum(axis=0, dtype=np.float64, out=sums[0])
    np.einsum("chw,chw->hw", centred, centred, dtype=np.float64, out=sums[1])
    h, w = image.shape
    pad = _full_pad(h, w) if full else (2 * h, 2 * w)
    return _Spectra((h, w), float(cm.sum()), pad, centred.astype(dtype, copy=False), sums, cm, full)


_REFERENCE_SPECTRA: OrderedDict[tuple, _Spectra] = OrderedDict()
REFERENCE_CACHE = 4  # reference images whose spectra a process keeps (a domain's probes share one)


def clear_reference_cache() -> None:
    """Forget the reference images' spectra this process keeps (the next search against each starts
    cold: a benchmark's per-task timings)."""
    _REFERENCE_SPECTRA.clear()


def _reference_spectra(spec: FeatureSpec, image: np.ndarray, dtype: type = SPECTRA_DTYPE) -> _Spectra:
    """:func:`_spectra` of a reference image, kept for the next search against the same image (the
    planner's domain probes and an element's recoveries register against one desired image):
    keyed by the image's bytes, so a changed image is never served stale."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    key = (spec, np.dtype(dtype).str, image.shape, hashlib.blake2b(image.tobytes(), digest_size=16).digest())
    hit = _REFERENCE_SPECTRA.get(key)
    if hit is None:
        hit = _REFERENCE_SPECTRA[key] = _spectra(spec, image, dtype)
        while len(_REFERENCE_SPECTRA) > REFERENCE_CACHE:
            _REFERENCE_SPECTRA.popitem(last=False)
    else:
        _REFERENCE_SPECTRA.move_to_end(key)
    return hit


class Reference:
    """A reference image and what a search derives from it alone, kept with it once
    :meth:`prepare` has made it: its spectra for a feature and precision (with the statistics of
    the overlaps a translation search reads of it) and its pyramid levels. A target holds one for
    its desired image (``servo.prepare_registrations``), so its final registration never derives
    that half; a feature it was not prepared for goes through the process cache, as a plain array
    does (keyed by the image's bytes, :data:`REFERENCE_CACHE`)."""

    def __init__(self, image: np.ndarray) -> None:
        self.image = np.ascontiguousarray(image, dtype=np.float32)
        self._spectra: dict[tuple, _Spectra] = {}
        self._levels: dict[int, Reference] = {}

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape

    def spectra(self, spec: FeatureSpec, dtype: type = SPECTRA_DTYPE) -> _Spectra:
        """:func:`_spectra` of the image for ``spec`` at precision ``dtype``: the prepared one, else
        the process cache's."""
        hit = self._spectra.get((spec, np.dtype(dtype).str))
        return _reference_spectra(spec, self.image, dtype) if hit is None else hit

    def reduced(self, width: int) -> Reference:
        """The image's first pyramid level at most ``width`` pixels wide (:func:`reduced`), itself a
        kept reference (``self`` where the image is no wider)."""
        if self.shape[1] <= width:
            return self
        hit = self._levels.get(width)
        if hit is None:
            hit = self._levels[width] = Reference(reduced(self.image, width))
        return hit

    def prepare(self, spec: FeatureSpec, search_width: int | None = None,
                dtype: type = SPECTRA_DTYPE) -> None:
        """Make and keep what a translation search of ``spec`` against this image reads of it
        (:func:`feature_search`, or with ``search_width`` :func:`pyramid_search`): the spectra of
        the level searched over every shift at its transform size and its overlaps' statistics, and
        the finest level's channels and row sums for the local refine."""
        coarse = self if search_width is None else self.reduced(search_width)
        A = coarse._kept(spec, dtype)
        if A.full:
            A.channels_at(A.pad)
            _reference_box(A, A.pad)
        else:
            A.channels_at((2 * A.shape[0], 2 * A.shape[1]))
            A.stat_spectra()
        if coarse is not self and (fine := self._kept(spec, dtype)).full:
            fine.row_sums()

    def _kept(self, spec: FeatureSpec, dtype: type) -> _Spectra:
        key = (spec, np.dtype(dtype).str)
        if key not in self._spectra:
            self._spectra[key] = _spectra(spec, self.image, dtype)
        return self._spectra[key]


def _image(reference: np.ndarray | Reference) -> np.ndarray:
    """The reference's image as an array."""
    return reference.image if isinstance(reference, Reference) else np.asarray(reference)


def _as_reference(reference: np.ndarray | Reference) -> Reference:
    """``reference`` itself, or a plain array as an unprepared :class:`Reference` (its spectra the
    process cache's)."""
    return reference if isinstance(reference, Reference) else Reference(reference)


def feature_search(
    reference: np.ndarray | Reference, moving: np.ndarray, spec: FeatureSpec,
    min_overlap: float = MIN_OVERLAP, dtype: type = SPECTRA_DTYPE,
) -> PhaseCorrelation:
    """Translation that maximises the correlation of the servo's own feature, over every shift.

    Parameters
    ----------
    reference, moving : (H, W) float arrays
        Grey images of one shape (NaN = no data); the reference may be a :class:`Reference`, which
        keeps what the search derives from it alone.
    spec : FeatureSpec
        The servo's feature: the correlation is that of its channels (the grey level for ``zn``,
        the 8 channels of ``mind`` pooled), so the peak is the minimum of the servo's ZN cost
        ``2 (1 - ρ)`` over integer shifts.
    min_overlap : float, optional
        Least fraction of the smaller of the two images' valid areas the views must share at a
        shift.
    dtype : type, optional
        Precision of the transforms (:data:`SPECTRA_DTYPE`; bench_registration compares double).

    Returns
    -------
    PhaseCorrelation
        ``shift = (du, dv)`` pixels (sub-pixel by a parabola) with ``moving(p) ≈ reference(p -
        shift)``; ``peak`` the correlation ρ there; ``psr`` the peak-to-sidelobe ratio of the ρ
        surface (outside ±4 pixels of the peak); ``here`` ρ at zero shift and ``spread`` the
        standard deviation of the surface (their ``gap``: how much better the views align
        elsewhere than as they are).

    Notes
    -----
    Masked normalised cross-correlation by FFT (Padfield, "Masked object registration in the
    Fourier domain", IEEE TIP 21(5), 2012): the sums over each shift's overlap of the channels,
    their squares and their products are six zero-padded correlations, so every shift is exact
    (no wrap-around) and normalised over its own overlap. Phase correlation weights every
    frequency equally and reads grey levels; across dates a field changing crop or a lake
    changing colour moves its peak, where the descriptor's correlation keeps it (bench_registration
    and bench_crossdate measure both on the NAIP series).
    Requiring ``min_overlap`` keeps small overlaps, whose correlation is noisy, from winning.
    """
    reference, moving = _as_reference(reference), np.asarray(moving)
    if reference.shape != moving.shape or len(reference.shape) != 2:
        raise ValueError(f"need two 2-D images of one shape, got {reference.shape} and {moving.shape}")
    return _search(reference.spectra(spec, dtype), _spectra(spec, moving, dtype), min_overlap)


def pyramid_search(
    reference: np.ndarray | Reference, moving: np.ndarray, spec: FeatureSpec, width: int,
    min_overlap: float = MIN_OVERLAP, dtype: type = SPECTRA_DTYPE,
) -> PhaseCorrelation:
    """:func:`feature_search` coarse to fine: every shift on the first Gaussian-pyramid level at most
    ``width`` pixels wide (:func:`reduced`), then its peak refined at the images' own resolution by a
    local search (:func:`_refine`: the same ρ, shift by shift, climbed from the coarse peak to a
    local maximum and its parabola), so the shift is that of :func:`feature_search` wherever the
    full-resolution peak is the one the coarse level found, at the cost of a search on a level with
    ``4^k`` times fewer pixels and one descriptor of each image. ``psr``, ``peak``, ``here`` and
    ``spread`` are the coarse surface's. Images no wider than ``width``: :func:`feature_search`."""
    reference, moving = _as_reference(reference), np.asarray(moving, np.float32)
    if reference.shape != moving.shape or len(reference.shape) != 2:
        raise ValueError(f"need two 2-D images of one shape, got {reference.shape} and {moving.shape}")
    small = reference.reduced(width)
    if small is reference:
        return feature_search(reference, moving, spec, min_overlap, dtype)
    coarse = feature_search(small, reduced(moving, width), spec, min_overlap, dtype)
    k = 2.0 ** round(np.log2(reference.shape[1] / small.shape[1]))  # pyrDown: pixel i on 2 i
    guess = (coarse.shift[0] * k, coarse.shift[1] * k)
    if coarse.peak == 0.0 and coarse.psr == 0.0:  # no valid shift at the coarse level
        return coarse
    shift = _refine(reference.spectra(spec, dtype), _spectra(spec, moving, dtype),
                    (int(round(guess[0])), int(round(guess[1]))), min_overlap, steps=int(k) + 2)
    return replace(coarse, shift=guess if shift is None else shift)


def _rho_many(A: _Spectra, B: _Spectra, shifts: list[tuple[int, int]], min_overlap: float) -> np.ndarray:
    """ρ of :func:`_surface` at each integer shift ``(du, dv)`` (``-inf`` where it is not valid): the
    same statistics over the same overlap, summed directly (reference pixel ``p`` against moving
    pixel ``p + shift``), and one :func:`_rho` for them all."""
    (h, w), stats = A.shape, np.zeros((6, len(shifts)))  # n, sa, sb, saa, sbb, sab
    for i, (du, dv) in enumerate(shifts):
        if abs(du) >= w or abs(dv) >= h:
            continue  # no overlap: n = 0, not valid
        ra = (slice(max(0, -dv), min(h, h - dv)), slice(max(0, -du), min(w, w - du)))
        rb = (slice(ra[0].start + dv, ra[0].stop + dv), slice(ra[1].start + du, ra[1].stop + du))
        if A.full and B.full:  # box sums of the rows' running totals
            n = float((ra[0].stop - ra[0].start) * (ra[1].stop - ra[1].start))
            sa, saa = _box(A.row_sums(), ra)
            sb, sbb = _box(B.row_sums(), rb)
        else:
            ma, mb = A.mask[ra], B.mask[rb]
            n = float((ma & mb).sum())
            sa, saa = (float(v[ra][mb].sum()) for v in A.sums)  # zero off A's own mask
            sb, sbb = (float(v[rb][ma].sum()) for v in B.sums)
        sab = float(np.einsum("chw,chw->", A.centred[(slice(None),) + ra], B.centred[(slice(None),) + rb]))
        stats[:, i] = n, sa, sb, saa, sbb, sab
    return _rho(*stats, A, B, min_overlap)[0]


def _box(rows: np.ndarray, box: tuple[slice, slice]) -> np.ndarray:
    """The sums over the pixels of ``box`` of the planes whose running totals along each row are
    ``rows`` (..., H, W + 1)."""
    part = rows[..., box[0], :]
    return (part[..., box[1].stop] - part[..., box[1].start]).sum(axis=-1)


def _refine(A: _Spectra, B: _Spectra, start: tuple[int, int], min_overlap: float, steps: int
            ) -> tuple[float, float] | None:
    """The local maximum of ρ (:func:`_rho_many`) reached from the integer shift ``start`` by steps to
    the best of the 8 neighbours (at most ``steps``), and its sub-pixel vertex (the parabola of
    :func:`_correlation`); None where no shift near ``start`` is valid."""
    rho: dict[tuple[int, int], float] = {}

    def around(c: tuple[int, int]) -> list[tuple[int, int]]:  # c and its 8 neighbours, each ρ known
        block = [(c[0] + i, c[1] + j) for j in (-1, 0, 1) for i in (-1, 0, 1)]
        new = [b for b in block if b not in rho]
        if new:
            rho.update(zip(new, map(float, _rho_many(A, B, new, min_overlap)), strict=True))
        return block

    def at(s: tuple[int, int]) -> float:
        return rho[s]

    c = start
    for _ in range(steps):
        best = max(around(c), key=at)
        if at(best) <= at(c):
            break
        c = best
    around(c)  # the vertex reads c's neighbours
    peak = at(c)
    if not np.isfinite(peak):
        return None

    def near(s: tuple[int, int]) -> float:
        v = at(s)
        return v if np.isfinite(v) else peak

    sx = _vertex(near((c[0] - 1, c[1])), peak, near((c[0] + 1, c[1])))
    sy = _vertex(near((c[0], c[1] - 1)), peak, near((c[0], c[1] + 1)))
    return float(c[0] + sx), float(c[1] + sy)


def _surface(A: _Spectra, B: _Spectra, min_overlap: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The ρ surface of :func:`feature_search` over every shift (reference ``A``, moving ``B``),
    ``-inf`` where a shift is not valid, and its valid mask, (2H, 2W): shift ``i`` at index ``i``,
    ``−i`` at ``2H − i``; None where no shift is."""
    h, w = A.shape
    padded = (2 * h, 2 * w)
    if A.full and B.full:  # the overlaps' statistics by box sums; one transform, the channels'
        pad = A.pad if min_overlap >= MIN_OVERLAP and A.pad == B.pad else padded
        ca, cb = A.channels_at(pad), B.channels_at(pad)
        cross = np.empty(cb.shape[1:], np.result_type(ca, cb))
        _cross(ca, cb, cross)
        sab = sfft.irfft2(cross, pad, axes=(-2, -1), overwrite_x=True)
        n, sa, sb, saa, sbb = _box_statistics(A, B, pad)
    else:
        pad = padded
        (ma, ta, qa), (mb, tb, qb) = A.stat_spectra().conj(), B.stat_spectra()
        # Σ_p x(p) y(p + s) for every shift s: the overlap's count, the sums and squares' sums of either
        # image over it, and the channels' products (one batched inverse transform)
        products = np.empty((6,) + mb.shape, np.result_type(ma, mb))
        for out, (x, y) in zip(products[:5], ((ma, mb), (ta, mb), (ma, tb), (qa, mb), (ma, qb)),
                               strict=True):
            np.multiply(x, y, out=out)
        _cross(A.channels_at(pad), B.channels_at(pad), products[5])
        # the sums stay single precision; each ufunc below casts them to double (no double copy)
        n, sa, sb, saa, sbb, sab = sfft.irfft2(products, padded, axes=(-2, -1), overwrite_x=True)
        del products
        n = np.rint(n, dtype=np.float64)  # counts: exact integers
    rho, valid = _rho(n, sa, sb, saa, sbb, sab, A, B, min_overlap)
    if not valid.any():
        return None
    return (rho, valid) if pad == padded else _embed(rho, valid, (h, w))


def _rho(n, sa, sb, saa, sbb, sab, A: _Spectra, B: _Spectra, min_overlap: float
         ) -> tuple[np.ndarray, np.ndarray]:
    """ρ of every shift from its overlap's statistics (arrays of one shape, reference ``A``, moving
    ``B``): the overlap's pixel count, either image's channel sums and squares' sums over it and the
    channels' products; ``-inf`` where a shift is not valid, and the valid mask. Valid: the overlap
    holds at least ``min_overlap`` of the smaller view and is not flat in either view. The one rule of
    :func:`_surface` (every shift) and :func:`_rho_many` (a few)."""
    f64 = np.float64
    n_ch = len(A.centred)
    n = np.multiply(n, n_ch, out=np.empty(np.shape(n), f64))
    valid = n >= min_overlap * n_ch * min(A.valid, B.valid)
    valid &= n > 0
    nn = np.maximum(n, 1.0, out=n)
    tmp = np.empty_like(n)
    va = np.subtract(saa, np.divide(np.multiply(sa, sa, out=tmp, dtype=f64), nn, out=tmp), dtype=f64)
    vb = np.subtract(sbb, np.divide(np.multiply(sb, sb, out=tmp, dtype=f64), nn, out=tmp), dtype=f64)
    num = np.subtract(sab, np.divide(np.multiply(sa, sb, out=tmp, dtype=f64), nn, out=tmp), dtype=f64)
    den = np.sqrt(np.maximum(np.multiply(va, vb, out=tmp), 1e-24, out=tmp), out=tmp)
    rho = np.divide(num, den, out=num)
    # an overlap flat in either view (its variance under FLAT_OVERLAP of the view's own, per sample)
    # has no correlation: there the transforms' rounding would be all of it
    valid &= va > FLAT_OVERLAP * A.variance * n
    valid &= vb > FLAT_OVERLAP * B.variance * n
    np.copyto(rho, -np.inf, where=~valid)
    return rho, valid


def _embed(rho: np.ndarray, valid: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """A surface of a smaller transform (shifts ``0..P − H`` first, the negative ones last) in the
    (2H, 2W) layout of :func:`_surface` (``-inf`` and invalid at the shifts it does not reach)."""
    (h, w), (p, q) = shape, rho.shape
    out, ok = np.full((2 * h, 2 * w), -np.inf), np.zeros((2 * h, 2 * w), bool)
    rows = ((slice(0, p - h + 1), slice(0, p - h + 1)), (slice(h, p), slice(3 * h - p, 2 * h)))
    cols = ((slice(0, q - w + 1), slice(0, q - w + 1)), (slice(w, q), slice(3 * w - q, 2 * w)))
    for rs, rd in rows:
        for cs, cd in cols:
            out[rd, cd], ok[rd, cd] = rho[rs, cs], valid[rs, cs]
    return out, ok


def _overlap(h: int, p: int, side: int) -> tuple[np.ndarray, np.ndarray]:
    """For every shift index ``i`` of an axis padded to ``p`` (shift ``i`` up to ``p − h``, shift
    ``i − p`` from ``h`` on; none between, where the two alias), the range ``[lo, hi)`` of one image's
    pixels that overlap the other image's ``h``: ``side`` +1 for the moved image's (``q = p + s``),
    −1 for the reference's (``p``)."""
    i = np.arange(p)
    s = side * np.where(i <= p - h, i, i - p)
    lo, hi = np.clip(s, 0, h), np.clip(h + s, 0, h)
    return lo, np.where((i <= p - h) | (i >= h), hi, lo)


def _box_statistics(A: _Spectra, B: _Spectra, pad: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """Where both masks are full: every shift's overlap size and the sums and squares' sums of
    either image over it, from their integral images: ``(n, sa, sb, saa, sbb)``, ``pad`` float64."""
    n, sa, saa = _reference_box(A, pad)
    sb, sbb = _overlap_sums(B, pad, 1)
    return n, sa, sb, saa, sbb


def _overlap_sums(S: _Spectra, pad: tuple[int, int], side: int) -> np.ndarray:
    """Every shift's sums and squares' sums of ``S`` (a full mask) over its overlap, ``(2,) + pad``:
    ``side`` +1 for the moving image, −1 for the reference (:func:`_overlap`); from the integral
    images, rows then columns (separable)."""
    h, w = S.shape
    (r0, r1), (c0, c1) = _overlap(h, pad[0], side), _overlap(w, pad[1], side)
    integral = S.integrals()
    rows = np.take(integral, r1, axis=1) - np.take(integral, r0, axis=1)
    return np.take(rows, c1, axis=2) - np.take(rows, c0, axis=2)


def _reference_box(A: _Spectra, pad: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference's half of :func:`_box_statistics`, ``(n, sa, saa)``: kept with its spectra (a
    domain's probes, a target's registrations)."""
    hit = A._more.get(("box", pad))
    if hit is None:
        h, w = A.shape
        (r0, r1), (c0, c1) = _overlap(h, pad[0], 1), _overlap(w, pad[1], 1)
        n = np.multiply.outer((r1 - r0).astype(np.float64), (c1 - c0).astype(np.float64))
        hit = A._more[("box", pad)] = (n, *_overlap_sums(A, pad, -1))
    return hit


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out = Σ_c conj(a_c) b_c`` over the channels, summed in channel order."""
    np.multiply(np.conj(a[0]), b[0], out=out)
    term = np.empty_like(out)
    for x, y in zip(a[1:], b[1:], strict=True):
        out += np.multiply(np.conj(x, out=term), y, out=term)


def _peak(surface: tuple[np.ndarray, np.ndarray] | None) -> float:
    """The highest ρ of a :func:`_surface` (0 where no shift is valid)."""
    return 0.0 if surface is None else float(surface[0].max())


def _search(A: _Spectra, B: _Spectra, min_overlap: float) -> PhaseCorrelation:
    """:func:`feature_search` on the two images' spectra (reference ``A``, moving ``B``)."""
    return _correlation(_surface(A, B, min_overlap))


def _correlation(surface: tuple[np.ndarray, np.ndarray] | None) -> PhaseCorrelation:
    """:func:`feature_search`'s result from its :func:`_surface`: the peak, its sub-pixel shift,
    its psr, ρ at zero shift and the surface's spread."""
    if surface is None:
        return PhaseCorrelation((0.0, 0.0), 0.0, 0.0)
    rho, valid = surface
    h2, w2 = rho.shape
    h, w = h2 // 2, w2 // 2
    here = float(rho[0, 0]) if valid[0, 0] else float("nan")
    spread = float(rho[valid].std())
    iy, ix = np.unravel_index(int(np.argmax(rho)), rho.shape)
    peak = float(rho[iy, ix])
    dy = np.minimum(np.abs(np.arange(2 * h) - iy), 2 * h - np.abs(np.arange(2 * h) - iy))
    dx = np.minimum(np.abs(np.arange(2 * w) - ix), 2 * w - np.abs(np.arange(2 * w) - ix))
    side = valid & ((dy[:, None] > 4) | (dx[None, :] > 4))
    sv = rho[side]
    psr = float((peak - sv.mean()) / max(sv.std(), 1e-12)) if sv.size > 1 else 0.0

    def at(y: int, x: int) -> float:
        v = rho[y % (2 * h), x % (2 * w)]
        return float(v) if np.isfinite(v) else peak

    sx = _vertex(at(iy, ix - 1), peak, at(iy, ix + 1))
    sy = _vertex(at(iy - 1, ix), peak, at(iy + 1, ix))
    du = (ix if ix < w else ix - 2 * w) + sx
    dv = (iy if iy < h else iy - 2 * h) + sy
    return PhaseCorrelation((float(du), float(dv)), psr, peak, here, spread)


@dataclass(frozen=True)
class Similarity:
    """In-plane similarity ``moving(p) ≈ reference(q)``, ``p = scale R(angle) (q - c) + c + shift``
    about the principal point ``c``; ``psr`` of the translation peak (see :func:`phase_correlation`)."""

    shift: tuple[float, float]
    angle: float = 0.0
    scale: float = 1.0
    psr: float = 0.0

    def matrix(self, center: tuple[float, float]) -> np.ndarray:
        """2x3 affine matrix of ``q -> p`` (pixels)."""
        c, s = self.scale * np.cos(self.angle), self.scale * np.sin(self.angle)
        A = np.array([[c, -s], [s, c]])
        ctr = np.asarray(center, dtype=float)
        t = ctr - A @ ctr + np.asarray(self.shift, dtype=float)
        return np.hstack([A, t[:, None]])


def _log_polar_spectrum(image: np.ndarray, size: int) -> np.ndarray:
    """Log-polar resampling of the high-pass-weighted amplitude spectrum (translation-invariant)."""
    h, w = image.shape
    window = cv2.createHanningWindow((w, h), cv2.CV_64F)
    amp = np.abs(np.fft.fftshift(np.fft.fft2(_prepare(image, window))))
    fy, fx = np.meshgrid(np.fft.fftshift(np.fft.fftfreq(h)), np.fft.fftshift(np.fft.fftfreq(w)),
                         indexing="ij")
    amp *= np.sqrt(fx * fx + fy * fy)  # ramp high-pass: the low frequencies carry no angle
    amp = cv2.resize(np.log1p(amp).astype(np.float32), (size, size), interpolation=cv2.INTER_AREA)
    radius = size / 2.0
    return cv2.warpPolar(amp, (size, size), (size / 2.0, size / 2.0), radius,
                         cv2.WARP_POLAR_LOG | cv2.INTER_LINEAR)


def rotation_scale(reference: np.ndarray, moving: np.ndarray, size: int = 128) -> tuple[float, float]:
    """Yaw (radians, counter-clockwise in the image) and scale of ``moving`` w.r.t. ``reference``.

    Parameters
    ----------
    reference, moving : (H, W) float arrays
        Grey images of one shape (NaN filled with the mean).
    size : int, optional
        Side of the square log-polar grid (angle and log-radius samples).

    Returns
    -------
    angle, scale : float
        ``moving`` ≈ ``reference`` rotated by ``angle`` and scaled by ``scale`` about the centre,
        up to a translation. The angle is defined modulo π (the amplitude spectrum is symmetric):
        :func:`similarity_registration` resolves it by the translation peak.

    Notes
    -----
    Fourier–Mellin: a rotation and a scaling of an image rotate and inversely scale its amplitude
    spectrum, which does not depend on translation; in log-polar coordinates both become shifts,
    found by :func:`phase_correlation`. Resolution ``π / size`` in angle and
    ``exp(log(size / 2) / size)`` in scale.

    References
    ----------
    .. [1] Reddy, B. S. and Chatterji, B. N., "An FFT-based technique for translation, rotation,
           and scale-invariant image registration", IEEE Trans. Image Processing 5(8), 1996.
    """
    a = _log_polar_spectrum(np.asarray(reference, dtype=np.float64), size)
    b = _log_polar_spectrum(np.asarray(moving, dtype=np.float64), size)
    pc = phase_correlation(a, b, bandwidth=1.0)
    d_rho, d_theta = pc.shift  # warpPolar: columns = log radius, rows = angle
    angle = 2.0 * np.pi * d_theta / size  # the spectrum rotates with the image
    log_base = np.log(size / 2.0) / size
    scale = float(np.exp(-d_rho * log_base))  # the spectrum shrinks when the image grows
    angle = float((angle + np.pi / 2) % np.pi - np.pi / 2)
    return angle, scale


#: Yaw [rad] and scale hypotheses the 4- and 6-DoF registration also tries, besides the log-polar
#: estimate: ±20° of yaw and ±17 % of altitude around the target, what a task that starts within the
#: plan's memory spacing can be off by.
YAW_HYPOTHESES = tuple(np.deg2rad(np.arange(-20.0, 20.1, 5.0)))
SCALE_HYPOTHESES = (0.85, 0.92, 1.0, 1.08, 1.17)
FULL_RESOLUTION_HYPOTHESES = 5  # the best coarse hypotheses scored again at full resolution
HYPOTHESIS_WIDTH = 100  # the hypotheses are scored on pyramid levels at most this wide [px]


def reduced(image: np.ndarray, width: int) -> np.ndarray:
    """``image`` (float32) halved by Gaussian-pyramid steps until it is at most ``width`` pixels wide
    (NaN spreads to the pixels whose kernel reaches it)."""
    out = np.asarray(image, np.float32)
    while out.shape[1] > width:
        out = cv2.pyrDown(out)
    return out


def _warp(image: np.ndarray, angle: float, scale: float, center: tuple[float, float]) -> np.ndarray:
    h, w = image.shape
    M = Similarity((0.0, 0.0), angle, scale).matrix(center)
    return cv2.warpAffine(np.asarray(image, np.float32), M, (w, h), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))


def similarity_registration(
    reference: np.ndarray | Reference,
    moving: np.ndarray,
    center: tuple[float, float],
    rotation_and_scale: bool = False,
    spec: FeatureSpec | None = None,
    scale: bool = True,
    dtype: type = SPECTRA_DTYPE,
    search_width: int | None = None,
) -> Similarity:
    """Similarity (translation; with ``rotation_and_scale``, yaw and scale too, or yaw only with
    ``scale`` false: the height known) of ``moving`` w.r.t. ``reference`` about ``center`` (pixels).
    The translation is :func:`feature_search` of the feature ``spec`` (default ZN).

    Yaw and scale: hypotheses, each scored by the correlation peak of ``moving`` against
    ``reference`` warped by it (on a pyramid level at most :data:`HYPOTHESIS_WIDTH` pixels wide,
    the :data:`FULL_RESOLUTION_HYPOTHESES` best again at full resolution, where the best one is
    registered): :func:`rotation_scale`'s log-polar estimate for both angles modulo π, and the grid
    :data:`YAW_HYPOTHESES` x :data:`SCALE_HYPOTHESES`. The log-polar estimate reads the grey
    levels' amplitude spectra, which a change of season or sensor rewrites, so that across dates it
    seldom finds the yaw; the grid, scored by the servo's own feature, finds it far more often (at
    full resolution). ``dtype``: the transforms' precision (:func:`feature_search`).
    ``search_width``: the translation alone is searched coarse to fine (:func:`pyramid_search`), every
    shift on the first pyramid level at most that wide.
    """
    spec = spec or FeatureSpec("zn")
    if not rotation_and_scale:
        pc = (feature_search(reference, moving, spec, dtype=dtype) if search_width is None
              else pyramid_search(reference, moving, spec, search_width, dtype=dtype))
        return Similarity(pc.shift, 0.0, 1.0, pc.psr)
    reference = _image(reference)
    angle, ratio = rotation_scale(reference, moving)
    ratio, scales = (ratio, SCALE_HYPOTHESES) if scale else (1.0, (1.0,))
    hypotheses = [(angle, ratio), (angle + np.pi, ratio)]
    hypotheses += [(float(a), s) for a in YAW_HYPOTHESES for s in scales]
    small_ref, small_mov = reduced(reference, HYPOTHESIS_WIDTH), reduced(moving, HYPOTHESIS_WIDTH)
    k = small_ref.shape[1] / np.shape(reference)[1]
    small_c = (center[0] * k, center[1] * k)
    small = _spectra(spec, small_mov, dtype)  # the moving image's spectra, once per level
    peaks = [_peak(_surface(_spectra(spec, _warp(small_ref, a, s, small_c), dtype), small, MIN_OVERLAP))
             for a, s in hypotheses]
    full = _spectra(spec, moving, dtype)
    best = None  # (peak, surface, angle, scale): only the best one's psr and shift are read
    for i in np.argsort(peaks)[::-1][:FULL_RESOLUTION_HYPOTHESES]:
        a, s = hypotheses[int(i)]
        surface = _surface(_spectra(spec, _warp(reference, a, s, center), dtype), full, MIN_OVERLAP)
        peak = _peak(surface)
        if best is None or peak > best[0]:
            best = (peak, surface, a, s)
    pc, a, s = _correlation(best[1]), best[2], best[3]
    return Similarity(pc.shift, float((a + np.pi) % (2 * np.pi) - np.pi), s, pc.psr)


def similarity_displacement(sim: Similarity, camera: Camera, depth: float) -> np.ndarray:
    """``cMd`` (4x4): the desired camera frame in the current one, for a camera at ``depth`` metres
    over a fronto-parallel plane when the desired image maps onto the current one by ``sim``.

    A ground point at normalized ``x_d`` in the desired view is at ``x_c = (Z* R x_d + t) / (Z* + t_z)``
    in the current one, so ``scale = Z* / (Z* + t_z)``, the shift is ``f t_xy / (Z* + t_z)`` and the
    angle is the yaw ``R``."""
    tz = depth * (1.0 / sim.scale - 1.0)
    zc = depth + tz
    t = np.array([sim.shift[0] * zc / camera.fx, sim.shift[1] * zc / camera.fy, tz])
    # The similarity is about the principal point: R (q - c) + c + shift. With the camera frame at
    # the principal point that is exactly the model above.
    R = rotation_from_thetau([0.0, 0.0, sim.angle])
    return homogeneous(R, t)


def displacement_twist(cMd: np.ndarray, dt: float) -> np.ndarray:
    """Constant twist (6,) that moves a camera by ``cMd`` in ``dt`` seconds (SE(3) logarithm of a
    displacement whose rotation is about one axis, inverse of :func:`~servonav.geometry.exponential_map`)."""
    from .geometry import thetau_from_rotation

    w = thetau_from_rotation(cMd[:3, :3])
    theta = float(np.linalg.norm(w))
    if theta < 1e-9:
        V = np.eye(3) + 0.5 * skew(w)
    else:
        k = skew(w)
        V = np.eye(3) + (1.0 - np.cos(theta)) / theta**2 * k + (theta - np.sin(theta)) / theta**3 * (k @ k)
    v = np.linalg.solve(V, cMd[:3, 3])
    return np.concatenate([v, w]) / dt


@dataclass
class BootstrapDecision:
    """What the bootstrap measured and decided (logged in the task's result)."""

    applied: bool
    reason: str
    shift_px: tuple[float, float] = (0.0, 0.0)
    angle_rad: float = 0.0
    scale: float = 1.0
    psr: float = 0.0
    displacement_m: float = 0.0
    cost_before: float | None = None
    cost_after: float | None = None
    max_displacement_m: float | None = None

    def to_json(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def bootstrap(
    desired: np.ndarray | Reference,
    current: np.ndarray,
    camera: Camera,
    depth: float,
    *,
    rotation_and_scale: bool,
    spec: FeatureSpec,
    min_psr: float,
    max_displacement: float | None,
    dt: float = 1.0,
    check_cost: bool = True,
    scale: bool = True,
    search_width: int | None = None,
) -> tuple[np.ndarray | None, BootstrapDecision]:
    """One-shot registration of ``current`` to ``desired`` turned into a twist, and its gate.

    Parameters
    ----------
    desired, current : (H, W) float32
        The desired image (from the model; or its :class:`Reference`, which keeps what the
        searches derive from it alone) and the current one (NaN = no data).
    camera : Camera
        Intrinsics of both images.
    depth : float
        Scene depth (m) at the image centre at the desired pose.
    rotation_and_scale : bool
        Estimate yaw and scale too (4 and 6 DoF), else only the translation.
    scale : bool
        With ``rotation_and_scale``: false estimates yaw only (a task whose height an altimeter holds).
    spec : FeatureSpec
        The servo's feature; the registered and unregistered images are compared by its cost.
    min_psr : float
        Least peak-to-sidelobe ratio of the translation peak.
    max_displacement : float or None
        Largest camera displacement (m) the plan expects here (e.g. the memory spacing); None: any.
    dt : float
        Seconds the twist is held.
    check_cost : bool
        Apply rule (2) below. Without it a translation's peak, at least the correlation at zero shift
        by construction, is its own check: the warped image's interpolation and lost border make the
        cost of a small shift noisier than the gain it measures (NAIP 2012, a robot 3.6 m from its
        element: the right 1.2 px shift at psr 4.5 refused on 1.12 against 1.06).
    search_width : int or None
        A translation's search coarse to fine from the first pyramid level at most this wide
        (:func:`pyramid_search`; None: every shift at the images' resolution).

    Returns
    -------
    twist, decision
        The twist (6,), or None when the gate refused it; the :class:`BootstrapDecision` either way.

    Notes
    -----
    The gate applies the registration only when (1) the peak is significant (``psr >= min_psr``),
    (2) with ``check_cost``, the current image warped by it matches the desired one better than
    unwarped (the servo's own cost falls; the positioning task asks for it where yaw and scale were
    estimated, whose hypotheses the search did not compare with the identity), and (3) the
    displacement is within ``max_displacement``. A repetitive scene
    (crop rows, parking lots) can give a strong peak one period away: (3) refuses it when the plan
    says the target is near. A refusal leaves the robot where it is; the servo starts from there.
    """
    h, w = desired.shape
    center = (float(camera.cx), float(camera.cy))
    sim = similarity_registration(desired, current, center, rotation_and_scale, spec, scale,
                                  search_width=search_width)
    cMd = similarity_displacement(sim, camera, depth)
    dist = float(np.linalg.norm(cMd[:3, 3]))
    dec = BootstrapDecision(False, "", sim.shift, sim.angle, sim.scale, sim.psr, dist,
                            max_displacement_m=max_displacement)
    if not np.isfinite(sim.psr) or sim.psr < min_psr:
        dec.reason = f"refused: weak correlation peak (psr {sim.psr:.1f} < {min_psr:g})"
        return None, dec
    if max_displacement is not None and dist > max_displacement:
        dec.reason = (f"refused: displacement {dist:.3g} m beyond the {max_displacement:.3g} m expected "
                      "(a peak elsewhere)")
        return None, dec
    if check_cost:
        # Current image brought into the desired view: p_current = M q_desired.
        back = cv2.warpAffine(np.asarray(current, np.float32), sim.matrix(center), (w, h),
                              flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))
        dec.cost_before = image_cost(spec, current, _image(desired))
        dec.cost_after = image_cost(spec, back, _image(desired))
        if not dec.cost_after < dec.cost_before:
            dec.reason = (f"refused: registered cost {dec.cost_after:.3g} not below the unregistered "
                          f"{dec.cost_before:.3g}")
            return None, dec
    dec.applied, dec.reason = True, f"applied: {dist:.3g} m (psr {sim.psr:.1f})"
    return displacement_twist(cMd, dt), dec


YAW_STEP = float(YAW_HYPOTHESES[1] - YAW_HYPOTHESES[0])  # the grid's yaw step [rad] (5°)
# its scale step (8 %)
SCALE_STEP = max(b / a for a, b in zip(SCALE_HYPOTHESES, SCALE_HYPOTHESES[1:], strict=False))


def hop_needs_similarity(wMa: np.ndarray, wMb: np.ndarray) -> bool:
    """Whether the bootstrap of a task from camera pose ``wMa`` to a target taken at ``wMb`` (4 x 4,
    cameras above the plane z = 0) searches yaw and scale: the hop turns the camera about its optical
    axis by more than the grid's yaw step (:data:`YAW_STEP`) or changes its height by more than its
    scale step (:data:`SCALE_STEP`).

    Within a step the grid's hypotheses nearest the truth are the identity and its neighbours, and
    the servo's own basin is wider (the pyramid's coarse levels servo wz and vz: bench_servo's field
    task starts within a step and runs no search). A lattice hop (one attitude and
    height: the planner's edges and the memory's elements) is a translation."""
    aRb = wMa[:3, :3].T @ wMb[:3, :3]
    yaw = abs(float(np.arctan2(aRb[1, 0], aRb[0, 0])))
    za, zb = float(wMa[2, 3]), float(wMb[2, 3])
    ratio = max(za, zb) / max(min(za, zb), 1e-12) if min(za, zb) > 0 else np.inf
    return yaw > YAW_STEP + 1e-9 or ratio > SCALE_STEP + 1e-9


def hop_needs_bootstrap(wMa: np.ndarray, wMb: np.ndarray, focal_px: float | None, depth_m: float | None,
                        within_px: float) -> bool:
    """Whether a task from camera pose ``wMa`` to a target taken at ``wMb`` (4 x 4) runs the bootstrap
    at all: the hop moves the view by more than ``within_px`` pixels (the target's focal length
    ``focal_px`` at its depth ``depth_m``; the positioning task passes ``final_registration_px``,
    the shift that is no distance to cover but a converged task's bias), or it needs the yaw and
    scale search (:func:`hop_needs_similarity`). Unknown focal length or depth: it does."""
    if focal_px is None or not depth_m or hop_needs_similarity(wMa, wMb):
        return True
    bMa = np.linalg.solve(wMb, wMa)
    return float(np.linalg.norm(bMa[:2, 3])) * focal_px / depth_m > within_px


def bootstrap_gate(positions: np.ndarray, index: int, spacing: float, factor: float = 1.5) -> float:
    """Largest bootstrap displacement (m) accepted when the task to element ``index`` starts:
    ``factor`` times the hop from the previous element (the median spacing for the first one)."""
    hop = float(np.linalg.norm(positions[index] - positions[index - 1])) if index > 0 else spacing
    return factor * max(hop, 1e-12)
