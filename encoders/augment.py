"""Image augmentations for self-supervised pretraining, on whole batches, with parameters drawn per image.

:func:`vanp_augment` is the training transform of VANP's official dataloader (its ``SocialNavDataset``,
torchvision on PIL images, one image at a time) rewritten for float batches ``(B, 3, H, W)`` in [0, 1]:

=====================================  ==========================================================
official (torchvision / PIL)           here
=====================================  ==========================================================
RandomResizedCrop (area 0.08-1,        the same ranges, one affine ``grid_sample`` (bilinear, not
ratio 3/4-4/3), bicubic                bicubic); a crop that would not fit is clipped to the image
RandomHorizontalFlip(0.5)              the same (the future positions are not mirrored, as there)
RandomAutocontrast(0.4)                the same: each channel stretched to [0, 1]
ColorJitter(0.4, 0.4, 0.2, 0.1), 0.8   brightness, contrast, saturation in that order (torchvision:
                                       a random order); hue as a rotation of the YIQ chroma plane
                                       (torchvision: a shift in HSV)
RandomGrayscale(0.2)                   the same (ITU-R 601 luma)
GaussianBlur(0.6), sigma 0.1-2 px      the same, sigma scaled to the image height (the official
at 98x126                              images are 98 px high: 0.07-1.3 px at 64 px)
Solarization(0.5)                      the same: values >= 0.5 inverted (PIL: >= 128)
=====================================  ==========================================================

Every draw comes from torch's global generator (the one ``mvbench pretrain`` saves and restores) unless
a ``generator`` is given, so a resumed run augments exactly as an uninterrupted one.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

#: The official dataloader's probabilities and ranges.
CROP_AREA, CROP_RATIO = (0.08, 1.0), (3 / 4, 4 / 3)
P_FLIP, P_AUTOCONTRAST, P_JITTER, P_GRAY, P_BLUR, P_SOLARIZE = 0.5, 0.4, 0.8, 0.2, 0.6, 0.5
BRIGHTNESS, CONTRAST, SATURATION, HUE = 0.4, 0.4, 0.2, 0.1
BLUR_SIGMA, BLUR_AT_HEIGHT = (0.1, 2.0), 98
_LUMA = (0.299, 0.587, 0.114)


def _uniform(n: int, low: float, high: float, generator, device) -> torch.Tensor:
    return low + (high - low) * torch.rand(n, generator=generator).to(device)


def _coin(n: int, p: float, generator) -> torch.Tensor:
    """``(n,)`` bool on the CPU: which images a transform of probability ``p`` applies to."""
    return torch.rand(n, generator=generator) < p


def _apply(x: torch.Tensor, where: torch.Tensor, transform, *args) -> torch.Tensor:
    """``x`` with ``transform`` applied to the images ``where`` is set (and only those computed)."""
    idx = where.nonzero().flatten().to(x.device)
    if len(idx):
        x = x.index_copy(0, idx, transform(x.index_select(0, idx), *args))
    return x


def _gray(x: torch.Tensor) -> torch.Tensor:
    return (x * x.new_tensor(_LUMA)[:, None, None]).sum(dim=1, keepdim=True)


def random_resized_crop(x: torch.Tensor, flip: torch.Tensor, generator=None) -> torch.Tensor:
    """A random crop of each image (area and aspect ratio as torchvision's) resized to the full size, mirrored
    left-right where ``flip`` ``(B,)`` is set."""
    b, dev = x.shape[0], x.device
    area = _uniform(b, *CROP_AREA, generator, dev)
    ratio = torch.exp(_uniform(b, math.log(CROP_RATIO[0]), math.log(CROP_RATIO[1]), generator, dev))
    w, h = torch.sqrt(area * ratio).clamp(max=1.0), torch.sqrt(area / ratio).clamp(max=1.0)  # fractions of the side
    cx = (1 - w) * (2 * torch.rand(b, generator=generator).to(dev) - 1)  # crop centres, in [-1, 1] units
    cy = (1 - h) * (2 * torch.rand(b, generator=generator).to(dev) - 1)
    theta = torch.zeros(b, 2, 3, device=dev, dtype=x.dtype)
    theta[:, 0, 0] = torch.where(flip, -w, w)
    theta[:, 0, 2], theta[:, 1, 1], theta[:, 1, 2] = cx, h, cy
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)


def _autocontrast(x: torch.Tensor) -> torch.Tensor:
    low, high = x.amin(dim=(2, 3), keepdim=True), x.amax(dim=(2, 3), keepdim=True)
    span = high - low
    return torch.where(span > 0, (x - low) / span.clamp(min=1e-8), x)


def _color_jitter(x: torch.Tensor, generator=None) -> torch.Tensor:
    b, dev = x.shape[0], x.device

    def factor(amount):
        return _uniform(b, 1 - amount, 1 + amount, generator, dev)[:, None, None, None]

    x = (x * factor(BRIGHTNESS)).clamp(0, 1)
    mean = _gray(x).mean(dim=(2, 3), keepdim=True)
    x = ((x - mean) * factor(CONTRAST) + mean).clamp(0, 1)
    gray = _gray(x)
    x = ((x - gray) * factor(SATURATION) + gray).clamp(0, 1)
    # hue: rotate the chroma (I, Q) of YIQ by 2*pi*h, h in [-HUE, HUE]
    yiq = x.new_tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
    angle = 2 * math.pi * _uniform(b, -HUE, HUE, generator, dev)
    c, s = torch.cos(angle), torch.sin(angle)
    rot = torch.zeros(b, 3, 3, device=dev, dtype=x.dtype)
    rot[:, 0, 0], rot[:, 1, 1], rot[:, 1, 2], rot[:, 2, 1], rot[:, 2, 2] = 1, c, -s, s, c
    m = torch.linalg.inv(yiq) @ rot @ yiq  # (B, 3, 3), RGB -> RGB
    return torch.einsum("bij,bjhw->bihw", m, x).clamp(0, 1)


def _gaussian_blur(x: torch.Tensor, generator=None) -> torch.Tensor:
    b, c, h, w = x.shape
    scale = h / BLUR_AT_HEIGHT
    sigma = _uniform(b, BLUR_SIGMA[0] * scale, BLUR_SIGMA[1] * scale, generator, x.device)
    radius = math.ceil(3 * BLUR_SIGMA[1] * scale)
    offsets = torch.arange(-radius, radius + 1, device=x.device, dtype=x.dtype)
    kernel = torch.exp(-(offsets[None] ** 2) / (2 * sigma[:, None] ** 2))
    kernel = (kernel / kernel.sum(dim=1, keepdim=True)).repeat_interleave(c, dim=0)  # (B * C, k)
    flat = F.pad(x.reshape(1, b * c, h, w), (radius,) * 4, mode="reflect")
    flat = F.conv2d(flat, kernel[:, None, None, :], groups=b * c)  # along the width
    flat = F.conv2d(flat, kernel[:, None, :, None], groups=b * c)  # along the height
    return flat.reshape(b, c, h, w)


def vanp_augment(x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """VANP's training augmentation (table above) of float images ``(B, 3, H, W)`` in [0, 1], each image its own draw."""
    b = x.shape[0]
    x = random_resized_crop(x, _coin(b, P_FLIP, generator).to(x.device), generator)
    x = _apply(x, _coin(b, P_AUTOCONTRAST, generator), _autocontrast)
    x = _apply(x, _coin(b, P_JITTER, generator), _color_jitter, generator)
    x = _apply(x, _coin(b, P_GRAY, generator), lambda y: _gray(y).expand_as(y))
    x = _apply(x, _coin(b, P_BLUR, generator), _gaussian_blur, generator)
    return _apply(x, _coin(b, P_SOLARIZE, generator), lambda y: torch.where(y >= 0.5, 1 - y, y))
