"""The cubic spline of paper Eq. 3: normalisation, gradient moments, the paper's own form."""

import math

import numpy as np
import pytest
from helpers.reference import kernel_gradients, kernel_values

H = 0.02


def quadrature_grid(h: float, n: int = 81):
    """Cell centres of a fine cubic grid covering the support [-2h, 2h]^3, and the cell volume."""
    edge = np.linspace(-2 * h, 2 * h, n + 1)
    centres = 0.5 * (edge[1:] + edge[:-1])
    x, y, z = np.meshgrid(centres, centres, centres, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return pts, (edge[1] - edge[0]) ** 3


def test_normalisation_integral_is_one():
    pts, dv = quadrature_grid(H)
    r = np.sqrt((pts**2).sum(axis=1))
    assert kernel_values(r, H).sum() * dv == pytest.approx(1.0, abs=2e-3)


def test_matches_paper_form():
    """(1/4pi h^3) [(2-q)^3 - 4(1-q)^3] for q < 1, (2-q)^3 for 1 <= q < 2, 0 beyond."""
    q = np.linspace(0, 2.5, 251)
    paper = np.where(q < 1, (2 - q) ** 3 - 4 * (1 - q) ** 3, np.where(q < 2, (2 - q) ** 3, 0.0))
    paper = np.clip(paper, 0, None) / (4 * math.pi * H**3)
    assert np.allclose(kernel_values(q * H, H), paper, rtol=1e-12, atol=1e-9)


def test_gradient_moments():
    """Zeroth moment of grad W vanishes; first moment int x (x) grad W dV = -I."""
    pts, dv = quadrature_grid(H)
    grad = kernel_gradients(pts, H)
    assert np.abs(grad.sum(axis=0) * dv).max() < 1e-8 / H
    first = np.einsum("ka,kb->ab", pts, grad) * dv
    assert np.allclose(first, -np.eye(3), atol=5e-3)


def test_gradient_is_derivative_of_value():
    r = np.linspace(0.05, 1.95, 40) * H
    eps = 1e-7 * H
    numeric = (kernel_values(r + eps, H) - kernel_values(r - eps, H)) / (2 * eps)
    vec = np.zeros((r.size, 3))
    vec[:, 0] = r
    analytic = kernel_gradients(vec, H)[:, 0]
    assert np.allclose(analytic, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())


def test_lattice_sum_at_paper_spacing():
    """On the paper's lattice (dx = h) the particle sum of W dV is 1 to within 1 %."""
    k = np.arange(-3, 4)
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) * H
    r = np.sqrt((pts**2).sum(axis=1))
    assert kernel_values(r, H).sum() * H**3 == pytest.approx(1.0, abs=0.01)
