"""Opt-in finite-element cross-check of the indentation curve (``DAFOES_FE_CHECK=1``, about 30 s).

An axisymmetric solve in PyTorch: a 13 mm compressible neo-Hookean layer (bulk/shear 50, so
nu = 0.49 as in :mod:`dafoes_ros.sim.physics`) bonded to the table, 30 mm in radius, pressed by a
rigid frictionless sphere-ended cylinder of radius 2.5 mm (penalty contact on the top nodes), Q1
elements with the volumetric term at the centroid (no locking), Newton with element Hessians from
``torch.func`` and a backtracking line search, 0.25 mm depth steps. A 0.125 mm mesh changes the
force by 1.4 % at 0.1 mm and under 0.5 % from 1 mm. It converges to d = 1.8 R (4.5 mm); deeper, Newton
stalls on both meshes (not investigated).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from dafoes_ros.sim.physics import indentation_shape

pytestmark = pytest.mark.skipif(os.environ.get('DAFOES_FE_CHECK') != '1', reason='DAFOES_FE_CHECK=1 runs it')

RADIUS, THICKNESS, WIDTH = 2.5, 13.0, 30.0  # mm
BULK = 50.0  # shear modulus 1
PENALTY = 1e3


def graded(span: float, total: float, fine: float, coarse: int, ratio: float) -> np.ndarray:
    head = np.linspace(0.0, span, round(span / fine) + 1)
    steps = fine * ratio ** np.arange(1, coarse + 1)
    steps *= (total - span) / steps.sum()
    return np.concatenate([head, span + np.cumsum(steps)])


def solve(depths: list[float], fine: float = 0.25) -> list[float]:
    """Indentation force (shear modulus x mm^2) at each depth (mm)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    import torch
    from torch.func import grad, hessian, vmap

    torch.set_default_dtype(torch.float64)
    torch.set_num_threads(1)  # small tensors: threads only add overhead
    rs = graded(7.0, WIDTH, fine, 20, 1.15)
    zs = -graded(5.0, THICKNESS, fine, 16, 1.12)[::-1]
    nr, nz = len(rs), len(zs)
    grid_r, grid_z = np.meshgrid(rs, zs, indexing='ij')
    nodes = torch.tensor(np.stack([grid_r.ravel(), grid_z.ravel()], 1))
    idx = np.arange(nr * nz).reshape(nr, nz)
    el = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    elems = torch.tensor(el)
    g = 1.0 / math.sqrt(3.0)
    points = [(-g, -g), (g, -g), (g, g), (-g, g), (0.0, 0.0)]  # 4 Gauss points, then the centroid
    xe = nodes[elems]
    shapes, grads, radii, dets = [], [], [], []
    for xi, eta in points:
        n = (
            torch.tensor(
                [(1 - xi) * (1 - eta), (1 + xi) * (1 - eta), (1 + xi) * (1 + eta), (1 - xi) * (1 + eta)]
            )
            / 4
        )
        dn = (
            torch.tensor(
                [[-(1 - eta), -(1 - xi)], [1 - eta, -(1 + xi)], [1 + eta, 1 + xi], [-(1 + eta), 1 - xi]]
            )
            / 4
        )
        jac = torch.einsum('eka,kb->eab', xe, dn)
        det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
        inv = (
            torch.stack(
                [
                    torch.stack([jac[:, 1, 1], -jac[:, 0, 1]], -1),
                    torch.stack([-jac[:, 1, 0], jac[:, 0, 0]], -1),
                ],
                -2,
            )
            / det[:, None, None]
        )
        shapes.append(n)
        grads.append(torch.einsum('kb,eba->eka', dn, inv))
        radii.append(torch.einsum('k,ek->e', n, xe[..., 0]))
        dets.append(det)
    shape = torch.stack(shapes)
    dndx, rgp, detg = torch.stack(grads, 1), torch.stack(radii, 1), torch.stack(dets, 1)

    def element(ue: torch.Tensor, dn: torch.Tensor, r: torch.Tensor, det: torch.Tensor) -> torch.Tensor:
        gu = torch.einsum('gki,gkj->gij', ue.expand(5, 4, 2), dn)
        f11, f12, f21, f22 = 1 + gu[:, 0, 0], gu[:, 0, 1], gu[:, 1, 0], 1 + gu[:, 1, 1]
        f33 = 1 + (shape @ ue[:, 0]) / r
        j = (f11 * f22 - f12 * f21) * f33
        i1 = f11**2 + f12**2 + f21**2 + f22**2 + f33**2
        dv = 2 * math.pi * r * det
        iso = 0.5 * (i1 * j ** (-2 / 3) - 3)
        return (iso[:4] * dv[:4]).sum() + 0.5 * BULK * (j[4] - 1) ** 2 * dv[4] * 4

    top = idx[:, -1]
    area = torch.tensor(np.gradient(rs)) * 2 * math.pi * torch.clamp(torch.tensor(rs), min=fine / 4)

    def contact(un: torch.Tensor, xn: torch.Tensor, w: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        p = xn + un
        centre = -d + RADIUS
        phi = torch.where(
            p[1] >= centre, p[0] - RADIUS, torch.sqrt(p[0] ** 2 + (p[1] - centre) ** 2 + 1e-14) - RADIUS
        )
        return 0.5 * PENALTY * w * torch.clamp(-phi, min=0.0) ** 2

    e_all, e_grad, e_hess = vmap(element), vmap(grad(element)), vmap(hessian(element))
    c_all = vmap(contact, in_dims=(0, 0, 0, None))
    c_grad, c_hess = (
        vmap(grad(contact), in_dims=(0, 0, 0, None)),
        vmap(hessian(contact), in_dims=(0, 0, 0, None)),
    )
    c_depth = vmap(grad(contact, argnums=3), in_dims=(0, 0, 0, None))
    ndof = 2 * nr * nz
    edof = np.stack([2 * el, 2 * el + 1], -1).reshape(-1, 8)
    tdof = np.stack([2 * top, 2 * top + 1], -1)
    rows = np.concatenate([np.repeat(edof, 8, axis=1).ravel(), np.repeat(tdof, 2, axis=1).ravel()])
    cols = np.concatenate([np.tile(edof, (1, 8)).ravel(), np.tile(tdof, (1, 2)).ravel()])
    fixed = np.zeros(ndof, bool)
    fixed[2 * idx[:, 0]] = fixed[2 * idx[:, 0] + 1] = True  # bonded to the table
    fixed[2 * idx[0, :]] = True  # the axis
    free = np.nonzero(~fixed)[0]

    def energy(u: np.ndarray, d: float) -> float:
        uu = torch.tensor(u).view(-1, 2)
        total = (
            e_all(uu[elems], dndx, rgp, detg).sum() + c_all(uu[top], nodes[top], area, torch.tensor(d)).sum()
        )
        return float(total)

    u, done, forces = np.zeros(ndof), 0.0, []
    for depth in depths:
        steps = max(1, math.ceil((depth - done) / 0.25))
        for k in range(1, steps + 1):
            d = done + (depth - done) * k / steps
            for _ in range(40):
                uu, dt = torch.tensor(u).view(-1, 2), torch.tensor(d)
                res = np.zeros(ndof)
                np.add.at(res, edof.ravel(), e_grad(uu[elems], dndx, rgp, detg).numpy().ravel())
                np.add.at(res, tdof.ravel(), c_grad(uu[top], nodes[top], area, dt).numpy().ravel())
                if np.abs(res[free]).max() < 1e-7:
                    break
                values = np.concatenate(
                    [
                        e_hess(uu[elems], dndx, rgp, detg).numpy().ravel(),
                        c_hess(uu[top], nodes[top], area, dt).numpy().ravel(),
                    ]
                )
                stiffness = sp.coo_matrix((values, (rows, cols)), shape=(ndof, ndof)).tocsr()[free][:, free]
                du = spla.spsolve(stiffness.tocsc(), -res[free])
                before, step = energy(u, d), 1.0
                while step > 1e-4:
                    trial = u.copy()
                    trial[free] += step * du
                    after = energy(trial, d)
                    if np.isfinite(after) and after <= before:
                        break
                    step *= 0.5
                u = trial
            assert np.abs(res[free]).max() < 1e-5, f'Newton did not converge at {d} mm'
        done = depth
        uu = torch.tensor(u).view(-1, 2)
        forces.append(float(c_depth(uu[top], nodes[top], area, torch.tensor(depth)).sum()))
    return forces


def dimitriadis(chi: float, nu: float) -> float:
    """Dimitriadis et al. (2002) bonded-layer series at any nu (general form)."""
    a = -(1.2876 - 1.4678 * nu + 1.3442 * nu**2) / (1 - nu)
    b = (0.6387 - 1.0277 * nu + 1.5164 * nu**2) / (1 - nu)
    pi = math.pi
    return (
        1
        - 2 * a / pi * chi
        + 4 * a**2 / pi**2 * chi**2
        - 8 / pi**3 * (a**3 + 4 * pi**2 * b / 15) * chi**3
        - 16 * a / pi**4 * (a**3 + 3 * pi**2 * b / 5) * chi**4
    )


def test_the_model_against_a_finite_element_solve() -> None:
    depths = [0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
    forces = solve(depths)
    nu = (3 * BULK - 2) / (2 * (3 * BULK + 1))
    e_star = 2 * (1 + nu) / (1 - nu**2)
    for depth, fe in zip(depths, forces, strict=True):
        chi = math.sqrt(RADIUS * depth) / THICKNESS
        hertz = 4 / 3 * e_star * math.sqrt(RADIUS) * depth**1.5 * dimitriadis(chi, nu)
        model = e_star * RADIUS**2 * indentation_shape(depth / RADIUS) * dimitriadis(chi, nu)
        if depth <= 0.1:
            assert fe == pytest.approx(hertz, rel=0.02)  # the solver meets Hertz at small depths
        # the model is as stiff at small depths, stiffer deeper: 3 % at 0.2 R, 8 % at R, 16 % at 1.4 R
        assert 0.98 < model / fe < 1.2
