"""Camera images of the simulated rig: the phantom, its deformation, and the forceps.

A small ray-cast renderer in NumPy and OpenCV (no GL context needed): everything static
(table, phantom block, lighting of the flat surfaces, vignetting) is computed once per
camera; per frame only the pixels around the contact are re-shaded from the surface
displacement and the friction stretch of :mod:`dafoes_ros.sim.physics` (each pixel's ray
intersected with the dented surface, so a dent of several mm shows its walls and the parallax
of its depth), then the forceps
are drawn as shaded quads. Two visual domains (:data:`DOMAINS`): ``dafoes`` (the D405
about 10 cm from the phantom, white light, plain silicone, steel forceps) and
``dvrk_like`` (an endoscope-like view: farther, steeper, narrower field of view, light at
the camera, red wet tissue, dark instrument).

Conventions: base frame of the robot (z up); camera optical frame x right, y down, z
forward; pixel centres at integer coordinates (OpenCV / ROS CameraInfo).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from dafoes_ros.sim.physics import ContactState, PhantomGeometry, SimError, lookup, surface_sag

Vec3 = tuple[float, float, float]
Rgb = tuple[float, float, float]

#: Closest distance to the camera drawn (m); the tool is clipped there.
NEAR_M = 0.02
#: Darkening at the bottom of the dent (light it cannot reach), scaled by the local sag.
DENT_OCCLUSION = 0.5
#: Bisection steps of a ray's hit on the dent (depth / 2^14: well under a micrometre).
DENT_BISECTIONS = 14
#: Noise frames kept per renderer.
NOISE_BANK = 8
#: Sub-pixel scale of OpenCV's drawing (``shift`` = 4 bits).
SUBPIXEL = 16.0

#: Phantom colours a scene may name (the paper's folder names encode a colour), RGB 0-1.
COLOURS: dict[str, Rgb] = {
    'white': (0.86, 0.85, 0.80),
    'pink': (0.90, 0.62, 0.62),
    'red': (0.72, 0.22, 0.20),
    'blue': (0.45, 0.58, 0.82),
    'yellow': (0.90, 0.80, 0.45),
}


@dataclass(frozen=True)
class VisualDomain:
    """How one rig looks: viewpoint, optics, lighting, materials, sensor noise."""

    name: str
    #: Camera position relative to the phantom's centre (position 3), base frame (m).
    camera_offset: Vec3
    #: Horizontal field of view (deg).
    hfov_deg: float
    #: Direction towards the light (base frame); None: light at the camera.
    light_dir: Vec3 | None
    ambient: float
    diffuse: float
    specular: float
    shininess: float
    table_rgb: Rgb
    #: Phantom albedo; None: the scene's colour.
    phantom_rgb: Rgb | None
    texture_contrast: float
    texture_scale_m: float
    shaft_rgb: Rgb
    jaw_rgb: Rgb
    shaft_radius_m: float
    vignette: float
    noise_std: float
    tint: Rgb = (1.0, 1.0, 1.0)


DOMAINS: dict[str, VisualDomain] = {
    'dafoes': VisualDomain(
        name='dafoes',
        camera_offset=(0.0, -0.075, 0.066),
        hfov_deg=73.0,
        light_dir=(0.3, -0.4, 1.0),
        ambient=0.35,
        diffuse=0.65,
        specular=0.35,
        shininess=25.0,
        table_rgb=(0.30, 0.30, 0.32),
        phantom_rgb=None,
        texture_contrast=0.06,
        texture_scale_m=0.004,
        shaft_rgb=(0.62, 0.64, 0.66),
        jaw_rgb=(0.78, 0.79, 0.80),
        shaft_radius_m=0.0025,
        vignette=0.15,
        noise_std=2.0,
    ),
    'dvrk_like': VisualDomain(
        name='dvrk_like',
        camera_offset=(0.035, -0.05, 0.115),
        hfov_deg=55.0,
        light_dir=None,
        ambient=0.2,
        diffuse=0.8,
        specular=0.6,
        shininess=60.0,
        table_rgb=(0.25, 0.08, 0.07),
        phantom_rgb=(0.70, 0.25, 0.22),
        texture_contrast=0.18,
        texture_scale_m=0.0025,
        shaft_rgb=(0.12, 0.12, 0.13),
        jaw_rgb=(0.55, 0.55, 0.57),
        shaft_radius_m=0.004,
        vignette=0.55,
        noise_std=3.0,
        tint=(1.0, 0.93, 0.85),
    ),
}


def domain(name: str) -> VisualDomain:
    """The visual domain called ``name`` (:class:`SimError` if unknown)."""
    return lookup(DOMAINS, name, 'visual domain')


def _unit(v: np.ndarray) -> np.ndarray:
    out: np.ndarray = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics (px) and pose: ``rotation`` (camera -> base) and ``position`` (base, m)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rotation: np.ndarray
    position: np.ndarray

    @classmethod
    def looking_at(
        cls, position: np.ndarray, target: np.ndarray, width: int, height: int, hfov_deg: float
    ) -> PinholeCamera:
        """A camera at ``position`` looking at ``target``, image rows pointing down the world z."""
        forward = _unit(np.asarray(target, dtype=float) - np.asarray(position, dtype=float))
        right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
        if np.linalg.norm(right) < 1e-6:
            right = np.array([1.0, 0.0, 0.0])
        right = _unit(right)
        down = np.cross(forward, right)
        fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        rotation = np.stack([right, down, forward], axis=1)
        centre = ((width - 1) / 2.0, (height - 1) / 2.0)
        return cls(width, height, fx, fx, *centre, rotation, np.asarray(position, dtype=float))

    def camera_matrix(self) -> list[float]:
        """``K`` row-major."""
        return [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N x 2) and depths (N) of base-frame points (N x 3)."""
        cam = (np.atleast_2d(points) - self.position) @ self.rotation
        z = cam[:, 2]
        safe = np.where(np.abs(z) < 1e-9, 1e-9, z)
        uv = np.stack([self.fx * cam[:, 0] / safe + self.cx, self.fy * cam[:, 1] / safe + self.cy], axis=1)
        return uv, z

    def rays(self) -> np.ndarray:
        """Unit ray directions (base frame) of every pixel, H x W x 3."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(float)
        cam = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)
        return _unit(cam @ self.rotation.T)


def _texture(x: np.ndarray, y: np.ndarray, scale: float) -> np.ndarray:
    """A smooth procedural texture in [-1, 1] of base-frame surface coordinates (m)."""
    k = 2.0 * math.pi / scale
    return (
        0.5 * np.sin(k * x + 1.3 * np.sin(0.37 * k * y))
        + 0.3 * np.sin(0.61 * k * y - 0.8 * np.cos(0.29 * k * x))
        + 0.2 * np.sin(1.7 * k * (x + y))
    )


class Renderer:
    """Renders camera frames of one phantom in one visual domain.

    Args:
        geometry: The phantom block.
        visual: The visual domain.
        colour: Phantom colour (a key of :data:`COLOURS`) when the domain does not fix it.
        width, height: Image size (px).
        seed: Seed of the sensor noise.

    """

    def __init__(
        self,
        geometry: PhantomGeometry,
        visual: VisualDomain,
        *,
        colour: str = 'white',
        width: int = 320,
        height: int = 240,
        seed: int = 0,
    ) -> None:
        if colour not in COLOURS:
            raise SimError(f'unknown phantom colour {colour!r}; known: {sorted(COLOURS)}')
        self.geometry = geometry
        self.visual = visual
        centre = np.array(geometry.centre, dtype=float)
        self.camera = PinholeCamera.looking_at(
            centre + np.array(visual.camera_offset), centre, width, height, visual.hfov_deg
        )
        self.albedo = np.array(visual.phantom_rgb or COLOURS[colour])
        self._rng = np.random.default_rng(seed)
        self._build_static()

    # -- static part -------------------------------------------------------------------
    def _light(self, view: np.ndarray) -> np.ndarray:
        if self.visual.light_dir is None:
            return view
        return np.broadcast_to(_unit(np.array(self.visual.light_dir, dtype=float)), view.shape)

    def _shade(self, normal: np.ndarray, view: np.ndarray, albedo: np.ndarray) -> np.ndarray:
        """Blinn-Phong: ``albedo (ambient + diffuse n.l) + specular (n.h)^p``, per pixel."""
        vis = self.visual
        light = self._light(view)
        lambert = np.clip(np.sum(normal * light, axis=-1, keepdims=True), 0.0, 1.0)
        half = _unit(light + view)
        spec = np.clip(np.sum(normal * half, axis=-1, keepdims=True), 0.0, 1.0) ** vis.shininess
        shaded: np.ndarray = albedo * (vis.ambient + vis.diffuse * lambert) + vis.specular * spec
        return shaded

    def _build_static(self) -> None:
        cam, g, vis = self.camera, self.geometry, self.visual
        rays = cam.rays()
        view = -rays
        top = g.top_centre
        z_top, z_table = top[2], top[2] - g.thickness
        half = np.array(g.size) / 2.0
        image = np.zeros((cam.height, cam.width, 3))
        depth = np.full((cam.height, cam.width), np.inf)

        def plane_hit(axis: int, value: float) -> tuple[np.ndarray, np.ndarray]:
            with np.errstate(divide='ignore', invalid='ignore'):
                t = (value - cam.position[axis]) / rays[..., axis]
            return t, cam.position + t[..., None] * rays

        t, hit = plane_hit(2, z_table)
        table = np.isfinite(t) & (t > 0)
        tex = _texture(hit[..., 0], hit[..., 1], 0.03)
        albedo = np.array(vis.table_rgb) * (1.0 + 0.1 * tex[..., None])
        image[table] = self._shade(np.array([0.0, 0.0, 1.0]), view, albedo)[table]
        depth[table] = t[table]
        for axis, sign in ((0, -1), (0, 1), (1, -1), (1, 1)):
            t, hit = plane_hit(axis, top[axis] + sign * half[axis])
            other = 1 - axis
            on = (
                (t > 0)
                & (t < depth)
                & (np.abs(hit[..., other] - top[other]) <= half[other])
                & (hit[..., 2] <= z_top)
                & (hit[..., 2] >= z_table)
            )
            normal = np.zeros(3)
            normal[axis] = sign
            image[on] = self._shade(normal, view, self.albedo * 0.9)[on]
            depth[on] = t[on]
        t, hit = plane_hit(2, z_top)
        on_top = (
            (t > 0)
            & (t < depth)
            & (np.abs(hit[..., 0] - top[0]) <= half[0])
            & (np.abs(hit[..., 1] - top[1]) <= half[1])
        )
        self._top_rows, self._top_cols = np.nonzero(on_top)
        self._top_xy = hit[on_top][:, :2]
        self._top_ray = rays[on_top]
        self._top_view = view[on_top]
        image[on_top] = self._top_colour(self._top_xy, np.array([0.0, 0.0, 1.0]), self._top_view)
        v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(float)
        r2 = ((u - cam.cx) / cam.width) ** 2 + ((v - cam.cy) / cam.height) ** 2
        self._gain = ((1.0 - vis.vignette * r2 / 0.5)[..., None] * np.array(vis.tint) * 255.0).astype(
            np.float32
        )
        self._static = image.astype(np.float32)
        # Sensor noise: a bank of frames, drawn from with a random offset per frame (cheap, not periodic).
        shape = (NOISE_BANK, cam.height + 1, cam.width + 1, 3)
        self._noise = (self._rng.standard_normal(shape, dtype=np.float32) * vis.noise_std).astype(np.float32)

    def _top_colour(self, xy: np.ndarray, normal: np.ndarray, view: np.ndarray) -> np.ndarray:
        tex = _texture(xy[:, 0], xy[:, 1], self.visual.texture_scale_m)
        albedo = self.albedo * (1.0 + self.visual.texture_contrast * tex[:, None])
        return self._shade(normal, view, albedo)

    # -- per frame ---------------------------------------------------------------------
    def surface(self, contact: ContactState) -> np.ndarray:
        """The phantom and table only (float RGB 0-1, before noise), deformed by ``contact``."""
        image = self._static.copy()
        if contact.depth <= 0.0 or contact.contact_radius <= 0.0:
            return image
        a = contact.contact_radius
        centre = contact.point[:2]
        reach = max(8.0 * a, 0.004)
        near = np.all(np.abs(self._top_xy - centre) < reach, axis=1)
        if not near.any():
            return image
        xy, ray, view = self._top_xy[near], self._top_ray[near], self._top_view[near]
        xy = dent_hit(xy, ray, centre, contact.depth, a)
        offset = xy - centre
        r = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
        slope = _sag_slope(r, contact.depth, a)
        normal = _unit(np.concatenate([(slope / r)[:, None] * offset, np.ones((len(r), 1))], axis=1))
        weight = np.minimum(1.0, a / r)[:, None]  # the stick stretch, decaying outside the contact
        shade = self._top_colour(xy - contact.stretch * weight, normal, view)
        occlusion = 1.0 - DENT_OCCLUSION * surface_sag(r, contact.depth, a) / contact.depth
        image[self._top_rows[near], self._top_cols[near]] = shade * occlusion[:, None]
        return image

    def render(self, contact: ContactState, tip_position: np.ndarray, tip_rotation: np.ndarray) -> np.ndarray:
        """One camera frame (H x W x 3 uint8 RGB): deformed phantom, forceps, vignetting, noise."""
        image = self.surface(contact)
        self._draw_tool(image, np.asarray(tip_position, dtype=float), np.asarray(tip_rotation, dtype=float))
        image *= self._gain
        if self.visual.noise_std > 0:
            k, dy, dx = self._rng.integers(0, (NOISE_BANK, 2, 2))
            image += self._noise[k, dy : dy + image.shape[0], dx : dx + image.shape[1]]
        out: np.ndarray = np.clip(image, 0, 255).astype(np.uint8)
        return out

    def _draw_tool(self, image: np.ndarray, tip: np.ndarray, rotation: np.ndarray) -> None:
        """The forceps: shaft and jaws as shaded quads along the tool axis, tip first."""
        vis = self.visual
        axis = rotation[:, 2]  # flange -> tip
        segments = (
            (0.015, 0.25, vis.shaft_radius_m, vis.shaft_rgb),
            (0.0, 0.015, vis.shaft_radius_m * 0.8, vis.jaw_rgb),
        )
        for start, end, radius, rgb in segments:
            self._draw_cylinder(image, tip - axis * start, tip - axis * end, radius, np.array(rgb))

    def _draw_cylinder(
        self, image: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, rgb: np.ndarray
    ) -> None:
        """A cylinder from ``a`` to ``b`` (base frame): dark body, lit band, highlight, round end at ``a``."""
        cam = self.camera
        _, (za, zb) = cam.project(np.stack([a, b]))
        if min(za, zb) < NEAR_M:
            if max(za, zb) < NEAR_M:
                return
            keep = (max(za, zb) - NEAR_M) / abs(za - zb)
            a, b = (a, a + (b - a) * keep) if za > zb else (b + (a - b) * keep, b)
        uv, z = cam.project(np.stack([a, b]))
        along = uv[1] - uv[0]
        length = float(np.linalg.norm(along))
        perp = np.array([-along[1], along[0]]) / length if length > 1e-6 else np.array([1.0, 0.0])
        widths = cam.fx * radius / z
        for low, high, gain in ((-1.0, 1.0, 0.55), (-0.2, 0.8, 0.9), (0.25, 0.55, 1.3)):
            quad = [uv[0] + perp * widths[0] * low, uv[1] + perp * widths[1] * low,
                    uv[1] + perp * widths[1] * high, uv[0] + perp * widths[0] * high]  # fmt: skip
            colour = tuple(float(c) for c in np.clip(rgb * gain, 0.0, 1.0))
            points = np.round(np.array(quad) * SUBPIXEL).astype(np.int32)
            cv2.fillConvexPoly(image, points, colour, cv2.LINE_AA, 4)
        centre = tuple(round(float(c) * SUBPIXEL) for c in uv[0])
        colour = tuple(float(c) for c in np.clip(rgb * 0.7, 0.0, 1.0))
        cv2.circle(image, centre, round(float(widths[0]) * SUBPIXEL), colour, -1, cv2.LINE_AA, 4)


def dent_hit(xy: np.ndarray, ray: np.ndarray, centre: np.ndarray, depth: float, a: float) -> np.ndarray:
    """Where each pixel's ray meets the dented surface (base-frame x, y, m).

    ``xy`` is where the ray crosses the undeformed top; below it the ray has sunk
    ``s = t |ray_z|`` after ``t``, the surface ``sag(r(t))``: the hit is the root of
    ``s - sag``, negative at ``s = 0`` and positive at ``s = depth``, found by bisection (the
    dent's walls are steeper than a fixed-point iteration can follow at a few mm of depth).
    """
    drift = ray[:, :2] / np.maximum(-ray[:, 2:3], 1e-3)  # x, y travelled per metre of descent
    low, high = np.zeros(len(xy)), np.full(len(xy), depth)
    for _ in range(DENT_BISECTIONS):
        mid = 0.5 * (low + high)
        r = np.linalg.norm(xy + mid[:, None] * drift - centre, axis=1)
        above = mid < surface_sag(r, depth, a)
        low, high = np.where(above, mid, low), np.where(above, high, mid)
    hit: np.ndarray = xy + (0.5 * (low + high))[:, None] * drift
    return hit


def _sag_slope(r: np.ndarray, depth: float, a: float) -> np.ndarray:
    """``d sag / d r`` of :func:`~dafoes_ros.sim.physics.surface_sag` (negative: the dent deepens inwards)."""
    rho = r / a
    outer_rho = np.maximum(rho, 1.0)
    outer = (depth / math.pi) * (
        -2.0 * outer_rho * np.arcsin(1.0 / outer_rho) + 2.0 * np.sqrt(outer_rho**2 - 1.0) / outer_rho
    )
    slope: np.ndarray = np.where(rho <= 1.0, -depth * rho, outer) / a
    return slope
