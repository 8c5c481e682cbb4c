"""Torch versions of the 6D-rotation conversions in `foci_core.geometry.se3` (for losses and models).

Imported only by code that already needs torch, so that `foci_core` itself does not.
"""

from __future__ import annotations

import torch


def rot6d_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt (columns x, y, z), differentiable."""
    a, b = r6[..., :3], r6[..., 3:6]
    x = torch.nn.functional.normalize(a, dim=-1, eps=1e-8)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = torch.nn.functional.normalize(b, dim=-1, eps=1e-8)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def matrix_to_rot6d(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): first column then second column."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def vector9_to_matrix(vec: torch.Tensor) -> torch.Tensor:
    """(..., 9) xyz + 6D -> (..., 4, 4) homogeneous matrices."""
    rot = rot6d_to_matrix(vec[..., 3:9])
    out = torch.zeros(vec.shape[:-1] + (4, 4), dtype=vec.dtype, device=vec.device)
    out[..., :3, :3] = rot
    out[..., :3, 3] = vec[..., :3]
    out[..., 3, 3] = 1.0
    return out


def matrix_to_vector9(m: torch.Tensor) -> torch.Tensor:
    return torch.cat([m[..., :3, 3], matrix_to_rot6d(m[..., :3, :3])], dim=-1)


def geodesic_angle(r_a: torch.Tensor, r_b: torch.Tensor) -> torch.Tensor:
    """Angle (radians) between (..., 3, 3) rotations."""
    rel = r_a.transpose(-1, -2) @ r_b
    cos = (rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) / 2.0
    return torch.acos(cos.clamp(-1.0 + 1e-7, 1.0 - 1e-7))
