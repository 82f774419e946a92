"""Gabor filter bank and block sums of its phase-invariant response.

Response summed per block: the local energy |r| = sqrt(even^2 + odd^2) of a complex,
DC-free Gabor kernel, i.e. the amplitude of the quadrature pair. It does not depend on
where a wrinkle's crest falls inside the block, unlike the even (cosine) response alone.

The kernel's carrier runs along (cos theta, sin theta) in image coordinates (u right,
v down), so orientation theta answers to wrinkle lines perpendicular to it: theta is the
stretching direction that removes those wrinkles.

Two implementations of the same numbers:

* `FastGaborBank`: one real FFT of the whole image, then per orientation only the small
  window of the spectrum where the kernel's transfer function lives; its inverse FFT is the
  demodulated response on a coarse grid (|r| is unchanged by demodulation), summed into
  blocks with two small matrix products.
* `reference_block_responses`: the paper's description done literally, block by block,
  orientation by orientation, with `cv2.filter2D` (each block with its surrounding context
  so that both see the same pixels; wrap-around at the image border like the FFT).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
import scipy.fft


@dataclass(frozen=True)
class GaborParams:
    """Gabor bank and block grid.

    n_orientations: N, orientations theta_i = i * pi / N.
    wavelength: carrier wavelength in pixels (about the wrinkle spacing).
    sigma: envelope standard deviation across the wrinkle lines, pixels
        (default wavelength / 2, about one octave of bandwidth).
    aspect_ratio: gamma; the envelope is sigma / gamma long along the wrinkle lines.
    kernel_size: odd side of the spatial kernel (default: +-2.5 long-axis deviations).
    block_size: side of a block in pixels (the image is split into about H/block_size rows
        and W/block_size columns of blocks).
    min_block_cloth: share of a block's pixels that must be cloth for it to count as on
        the cloth.
    exclude_outline: sum a block's energy only over cloth pixels at least
        `outline_margin_px` (2.5 sigma, where the envelope has fallen to 4 %) from the
        table or the image's edge, so the step at the cloth's outline does not read as a
        wrinkle. Off in the paper's method, which sums over every cloth pixel.
    """

    n_orientations: int = 8
    wavelength: float = 24.0
    sigma: float | None = None
    aspect_ratio: float = 0.5
    kernel_size: int | None = None
    block_size: int = 60
    min_block_cloth: float = 0.3
    exclude_outline: bool = False

    def __post_init__(self) -> None:
        if self.n_orientations < 2:
            raise ValueError(
                f"GaborParams.n_orientations must be >= 2, got {self.n_orientations}"
            )
        if not self.wavelength > 2.0:
            raise ValueError(
                f"GaborParams.wavelength must be > 2 pixels (the Nyquist limit), got {self.wavelength}"
            )
        if self.sigma is not None and not self.sigma > 0:
            raise ValueError(f"GaborParams.sigma must be positive, got {self.sigma}")
        if not self.aspect_ratio > 0:
            raise ValueError(f"GaborParams.aspect_ratio must be positive, got {self.aspect_ratio}")
        if self.kernel_size is not None and (self.kernel_size < 3 or self.kernel_size % 2 == 0):
            raise ValueError(
                f"GaborParams.kernel_size must be an odd integer >= 3, got {self.kernel_size}"
            )
        if self.block_size <= 0:
            raise ValueError(f"GaborParams.block_size must be positive, got {self.block_size}")
        if not 0.0 < self.min_block_cloth <= 1.0:
            raise ValueError(
                f"GaborParams.min_block_cloth must be in (0, 1], got {self.min_block_cloth}"
            )

    @property
    def sigma_px(self) -> float:
        return self.sigma if self.sigma is not None else 0.5 * self.wavelength

    @property
    def outline_margin_px(self) -> int:
        return math.ceil(2.5 * self.sigma_px)

    @property
    def kernel_px(self) -> int:
        if self.kernel_size is not None:
            return self.kernel_size
        half = math.ceil(2.5 * self.sigma_px / min(self.aspect_ratio, 1.0))
        return 2 * half + 1

    @property
    def thetas(self) -> np.ndarray:
        return np.arange(self.n_orientations) * (np.pi / self.n_orientations)

    def check_fits(self, shape: tuple[int, int]) -> None:
        h, w = shape
        if self.kernel_px > min(h, w):
            raise ValueError(
                f"GaborParams.kernel_size {self.kernel_px} is larger than the image {w}x{h}; "
                "lower kernel_size, sigma or wavelength"
            )
        if self.block_size > min(h, w):
            raise ValueError(
                f"GaborParams.block_size {self.block_size} is larger than the image {w}x{h}"
            )


def gabor_kernel(params: GaborParams, theta: float) -> np.ndarray:
    """Complex DC-free Gabor kernel (kernel_px x kernel_px, complex128), rows = v, cols = u."""
    half = params.kernel_px // 2
    t = np.arange(-half, half + 1, dtype=np.float64)
    v, u = np.meshgrid(t, t, indexing="ij")
    along = u * math.cos(theta) + v * math.sin(theta)
    across = -u * math.sin(theta) + v * math.cos(theta)
    sigma = params.sigma_px
    envelope = np.exp(-(along**2 + (params.aspect_ratio * across) ** 2) / (2 * sigma**2))
    carrier = np.exp(1j * 2 * np.pi * along / params.wavelength)
    # Remove the DC response so smooth shading gradients do not read as wrinkles.
    carrier -= (envelope * carrier).sum() / envelope.sum()
    return envelope * carrier


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(x, y, w, h) of a bool or 0/1 uint8 mask's nonzero pixels, by cv2.boundingRect."""
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    return x, y, w, h


@dataclass(frozen=True)
class BlockGrid:
    """Block edges in pixels: block (i, j) spans rows v_edges[i]:v_edges[i+1] and
    columns u_edges[j]:u_edges[j+1]."""

    v_edges: np.ndarray
    u_edges: np.ndarray

    @classmethod
    def for_image(cls, shape: tuple[int, int], block_size: int) -> BlockGrid:
        h, w = shape
        rows, cols = max(1, round(h / block_size)), max(1, round(w / block_size))
        v_edges = np.round(np.linspace(0, h, rows + 1)).astype(int)
        u_edges = np.round(np.linspace(0, w, cols + 1)).astype(int)
        v_edges.flags.writeable = u_edges.flags.writeable = False  # shared by every map made with it
        return cls(v_edges=v_edges, u_edges=u_edges)

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.v_edges) - 1, len(self.u_edges) - 1

    def centers(self) -> np.ndarray:
        """(rows, cols, 2) pixel (u, v) of each block's centre."""
        cu = (self.u_edges[:-1] + self.u_edges[1:] - 1) / 2.0
        cv = (self.v_edges[:-1] + self.v_edges[1:] - 1) / 2.0
        uu, vv = np.meshgrid(cu, cv)
        return np.stack([uu, vv], axis=-1)

    def sums(self, image: np.ndarray) -> np.ndarray:
        """Exact per-block sums of a full-resolution (H, W) array via an integral image."""
        integral = cv2.integral(image.view(np.uint8) if image.dtype == bool else image)
        v, u = self.v_edges, self.u_edges
        return (
            integral[v[1:, None], u[None, 1:]]
            - integral[v[:-1, None], u[None, 1:]]
            - integral[v[1:, None], u[None, :-1]]
            + integral[v[:-1, None], u[None, :-1]]
        )


class FastGaborBank:
    """Block responses of the Gabor bank for images of one shape (built once, reused)."""

    def __init__(self, params: GaborParams, shape: tuple[int, int], grid: BlockGrid) -> None:
        params.check_fits(shape)
        self.params = params
        self.shape = shape
        h, w = shape
        sigma, gamma = params.sigma_px, params.aspect_ratio
        # Transfer-function spread in frequency bins (the wider, across-line axis decides),
        # and a coarse sampling fine enough to integrate |r| (step <= sigma / 2).
        spread_v = h / (2 * np.pi * sigma * min(gamma, 1.0))
        spread_u = w / (2 * np.pi * sigma * min(gamma, 1.0))
        self.mv = min(h, scipy.fft.next_fast_len(max(int(np.ceil(7 * spread_v)), int(np.ceil(2 * h / sigma)))))
        self.mu = min(w, scipy.fft.next_fast_len(max(int(np.ceil(7 * spread_u)), int(np.ceil(2 * w / sigma)))))
        n_rfft = w // 2 + 1
        transfers, indices, conjugate = [], [], []
        for theta in params.thetas:
            kernel = gabor_kernel(params, theta)
            cu, cv = w * math.cos(theta) / params.wavelength, h * math.sin(theta) / params.wavelength
            if cu < 0:  # |r| of conj(kernel) is the same; its spectrum lies at u >= 0
                kernel, cu, cv = np.conj(kernel), -cu, -cv
            # Correlation r = sum_t I(x + t) g(t) has spectrum F(k) * sum_t g(t) e^{+i k t};
            # the complex carrier e^{+i k0 t} puts that transfer function's peak at -k0.
            ku = int(round(-cu)) + np.arange(-(self.mu // 2), self.mu - self.mu // 2)
            kv = int(round(-cv)) + np.arange(-(self.mv // 2), self.mv - self.mv // 2)
            flat, conj = self._spectrum_indices(kv, ku, h, w, n_rfft)
            # ifftshift order: the window's centre bin goes to index 0 for the inverse FFT.
            # Shift the coarse samples by (step - 1) / 2 pixels so that sample p stands for
            # the pixel interval [p * step - 1/2, (p + 1) * step - 1/2), the cells that
            # cv2.resize(INTER_AREA) averages the mask over; |r| ignores the phase factor.
            shift_v, shift_u = (h / self.mv - 1) / 2, (w / self.mu - 1) / 2
            phase = np.exp(2j * np.pi * (kv[:, None] * shift_v / h + ku[None, :] * shift_u / w))
            transfers.append(np.fft.ifftshift(self._transfer(kernel, kv, ku, h, w) * phase))
            indices.append(np.fft.ifftshift(flat))
            conjugate.append(np.fft.ifftshift(conj))
        self._transfers = np.stack(transfers).astype(np.complex64)
        # The windows use only the low columns of the half spectrum (|u| below about a
        # third of w / 2): the column FFTs of the others are skipped (see block_responses).
        index_table = np.stack(indices)
        self._n_cols = int((index_table % n_rfft).max()) + 1
        self._indices = index_table // n_rfft * self._n_cols + index_table % n_rfft
        self._conjugate = np.stack(conjugate)
        # ifft2 divides by mv*mu where the full-size inverse would divide by h*w.
        self._scale = (self.mv * self.mu) / (h * w)
        self._weights_v = _coarse_block_weights(grid.v_edges, h, self.mv)
        self._weights_u = _coarse_block_weights(grid.u_edges, w, self.mu)
        # The coarse cells repeat their layout every `period` pixels (`cells` cells), so the
        # cloth's bounding box widened to whole periods is resized alone (see _cloth_share).
        self._period = (h // math.gcd(h, self.mv), w // math.gcd(w, self.mu))
        self._cells = (self.mv // math.gcd(h, self.mv), self.mu // math.gcd(w, self.mu))
        for table in (self._transfers, self._indices, self._conjugate, self._weights_v, self._weights_u):
            table.flags.writeable = False  # a bank is shared (see `fast_bank`)

    def _cloth_share(self, mask: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
        """(mv, mu) uint8: 255 x the cloth share of each coarse cell (cv2.resize's area
        average of the 0/255 mask, 8 bits kept), resized over the cloth's bounding box
        widened to whole periods of the cells' layout (the same cells, the same weights; a
        cell covered exactly half may round the other way) and 0 elsewhere."""
        share = np.zeros((self.mv, self.mu), np.uint8)
        x, y, bw, bh = box
        if bw == 0 or bh == 0:
            return share
        (pv, pu), (cv, cu) = self._period, self._cells
        i0, i1 = y // pv, -(-(y + bh) // pv)
        j0, j1 = x // pu, -(-(x + bw) // pu)
        crop = mask.view(np.uint8)[i0 * pv : i1 * pv, j0 * pu : j1 * pu] * np.uint8(255)
        share[i0 * cv : i1 * cv, j0 * cu : j1 * cu] = cv2.resize(
            crop, ((j1 - j0) * cu, (i1 - i0) * cv), interpolation=cv2.INTER_AREA
        )
        return share

    @staticmethod
    def _transfer(kernel: np.ndarray, kv: np.ndarray, ku: np.ndarray, h: int, w: int) -> np.ndarray:
        """sum_t g(t) exp(+2 pi i (kv tv / h + ku tu / w)) on the window's bins (separable)."""
        half = kernel.shape[0] // 2
        t = np.arange(-half, half + 1)
        e_v = np.exp(2j * np.pi * np.outer(kv, t) / h)
        e_u = np.exp(2j * np.pi * np.outer(ku, t) / w)
        return e_v @ kernel @ e_u.T

    @staticmethod
    def _spectrum_indices(
        kv: np.ndarray, ku: np.ndarray, h: int, w: int, n_rfft: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices into rfft2's half spectrum for the window's bins, and where to
        conjugate (bins with u < 0 come from their mirror, F(-k) = conj F(k) for real images)."""
        vv, uu = np.meshgrid(kv, ku, indexing="ij")
        u_signed = (uu + w // 2) % w - w // 2
        conj = u_signed < 0
        rows = np.where(conj, -vv, vv) % h
        return rows * n_rfft + np.abs(u_signed), conj

    def block_responses(
        self, gray: np.ndarray, mask: np.ndarray, cloth_box: tuple[int, int, int, int] | None = None
    ) -> np.ndarray:
        """(rows, cols, N) sums over each block's cloth pixels of |r_theta|.

        cloth_box: the mask's bounding box (x, y, w, h) as cv2.boundingRect gives it, passed
        when `gray` is zero outside it (as `prepare_gray` leaves it): the rows outside are not
        transformed. Without it the box is found, and every row is transformed."""
        box = cloth_box if cloth_box is not None else bounding_box(mask)
        # rfft2 = an rfft along the rows, then FFTs along the columns; only the columns the
        # windows use are transformed (the same numbers, about a third less work at 720x720).
        if cloth_box is None:
            half = scipy.fft.rfft(gray, axis=1, workers=1)[:, : self._n_cols]
        else:  # an all-zero row's transform is zero
            v0, v1 = box[1], box[1] + box[3]
            half = np.zeros((self.shape[0], self._n_cols), np.result_type(gray.dtype, np.complex64))
            half[v0:v1] = scipy.fft.rfft(gray[v0:v1], axis=1, workers=1)[:, : self._n_cols]
        spectrum = scipy.fft.fft(half, axis=0, workers=1, overwrite_x=True).ravel()
        windows = np.take(spectrum, self._indices)  # (the same gather as spectrum[indices], faster)
        np.conjugate(windows, out=windows, where=self._conjugate)
        windows *= self._transfers
        coarse = scipy.fft.ifft2(windows, axes=(1, 2), workers=1, overwrite_x=True)
        weighted = np.abs(coarse)
        weighted *= self._cloth_share(mask, box)
        # Block sums: W_v (rows x mv) @ A (mv x mu) @ W_u^T (mu x cols), per orientation,
        # then the inverse FFT's scale and the share's 1/255 (on the few sums, not the cells).
        sums = np.moveaxis(self._weights_v @ (weighted @ self._weights_u.T), 0, -1)
        sums *= self._scale / 255.0
        return sums


@functools.lru_cache(maxsize=8)
def fast_bank(params: GaborParams, shape: tuple[int, int]) -> tuple[BlockGrid, FastGaborBank]:
    """The block grid and filter bank for images of `shape` (check_fits first).

    Cached: building the bank's transfer functions costs several times a frame's filtering,
    and they depend only on the (frozen, hashable) parameters and the image size, so the
    one-off `wrinkle_map` and a fresh `WrinkleDetector` cost what a reused one does. A
    bounded cache of a pure function (its arrays are read-only), not state of the module's.
    """
    params.check_fits(shape)
    grid = BlockGrid.for_image(shape, params.block_size)
    return grid, FastGaborBank(params, shape, grid)


def _coarse_block_weights(edges: np.ndarray, n_pixels: int, n_samples: int) -> np.ndarray:
    """(blocks, n_samples): how many pixels of each block each coarse sample stands for.

    Sample p stands for [p * step - 1/2, (p + 1) * step - 1/2) and pixel x for
    [x - 1/2, x + 1/2), so block [a, b) is [a - 1/2, b - 1/2).
    """
    step = n_pixels / n_samples
    lo = np.arange(n_samples) * step - 0.5
    hi = lo + step
    lo_b, hi_b = edges[:-1, None] - 0.5, edges[1:, None] - 0.5
    return np.clip(np.minimum(hi, hi_b) - np.maximum(lo, lo_b), 0.0, None)


def reference_block_responses(
    gray: np.ndarray, mask: np.ndarray, params: GaborParams, grid: BlockGrid
) -> np.ndarray:
    """The literal per-block computation (slow): (rows, cols, N) sums of |r_theta|."""
    params.check_fits(gray.shape)
    kernels = [gabor_kernel(params, theta) for theta in params.thetas]
    pad = params.kernel_px // 2
    padded = np.pad(gray.astype(np.float32), pad, mode="wrap")
    rows, cols = grid.shape
    out = np.zeros((rows, cols, len(kernels)))
    for i in range(rows):
        v0, v1 = grid.v_edges[i], grid.v_edges[i + 1]
        for j in range(cols):
            u0, u1 = grid.u_edges[j], grid.u_edges[j + 1]
            crop = padded[v0 : v1 + 2 * pad, u0 : u1 + 2 * pad]
            cloth = mask[v0:v1, u0:u1]
            for n, kernel in enumerate(kernels):
                even = cv2.filter2D(crop, cv2.CV_32F, kernel.real.astype(np.float32), borderType=cv2.BORDER_CONSTANT)
                odd = cv2.filter2D(crop, cv2.CV_32F, kernel.imag.astype(np.float32), borderType=cv2.BORDER_CONSTANT)
                amplitude = np.hypot(even, odd)[pad:-pad, pad:-pad]
                out[i, j, n] = float((amplitude * cloth).sum())
    return out
