"""Rendering: the track is drawn once into an image; each frame is one affine warp of it.

``cv2.warpAffine`` only computes the output pixels, so a 96x96 heading-up view costs the same on a
5 km track as on a 1 km one. The image is kept with a fourth (constant) channel because OpenCV's
bilinear warp has a vectorised path for four channels and not for three; a colour conversion
then drops the fourth channel, and the RGB pixels are the same as a three-channel warp gives.
The car itself sits at a fixed place in a heading-up view, so it is a pre-computed sprite
pasted with one masked copy.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from regq_envs.racing.car import CarSpec
from regq_envs.racing.track import Track

GRASS_RGB = (58, 128, 52)
ROAD_RGB = (96, 96, 100)
STRIPE_RGB = (110, 110, 114)
EDGE_RGB = (235, 235, 235)
KERB_RGB = (200, 40, 40)
WALL_RGB = (40, 40, 45)
CAR_RGB = (30, 80, 230)
CAR_NOSE_RGB = (250, 210, 40)

Image = NDArray[np.uint8]


class TrackImage:
    """The whole track pre-rendered at ``ppm`` pixels per metre.

    ``rgba`` is the (H, W, 4) uint8 image (alpha 255) that views are warped from; ``image`` is
    its (H, W, 3) RGB view.

    Args:
        track: the track to draw.
        ppm: pixels per metre of the image.
    """

    def __init__(self, track: Track, ppm: float) -> None:
        self.ppm = ppm
        self.x_min, self.y_min, x_max, self.y_max = track.bounds()
        w = math.ceil((x_max - self.x_min) * ppm)
        h = math.ceil((self.y_max - self.y_min) * ppm)
        if w * h > 80_000_000:
            raise ValueError(f"track image would be {w}x{h} px; lower the resolution")
        # fixed grass texture: motion cues off the road (not a random draw of the episode)
        texture = np.random.default_rng(12345).integers(-14, 15, size=(h, w, 1), dtype=np.int16)
        img = (np.array(GRASS_RGB, dtype=np.int16) + texture).clip(0, 255).astype(np.uint8)
        self._draw(img, track)
        self.rgba = np.ascontiguousarray(cv2.cvtColor(img, cv2.COLOR_RGB2RGBA))

    @property
    def image(self) -> Image:
        """The (H, W, 3) uint8 RGB image (a view of ``rgba``)."""
        return self.rgba[..., :3]

    def to_px(self, xy: NDArray[np.float64]) -> NDArray[np.int32]:
        """World (k, 2) metres -> integer pixel (col, row), shifted for cv2's subpixel drawing."""
        col = (xy[:, 0] - self.x_min) * self.ppm
        row = (self.y_max - xy[:, 1]) * self.ppm
        return np.round(np.stack([col, row], axis=1) * 16).astype(np.int32)

    def _poly(self, img: Image, pts: NDArray[np.float64], rgb: tuple[int, int, int],
              width_m: float, closed: bool = True) -> None:
        thick = max(1, round(width_m * self.ppm))
        good = np.isfinite(pts).all(axis=1)
        # split at NaN gaps (walls leave gaps where another part of the road passes)
        runs, start = [], None
        for i, g in enumerate([*good.tolist(), False]):
            if g and start is None:
                start = i
            elif not g and start is not None:
                runs.append((start, i))
                start = None
        if closed and good.all():
            cv2.polylines(img, [self.to_px(pts)], True, rgb, thick, cv2.LINE_AA, 4)
            return
        for a, b in runs:
            if b - a >= 2:
                cv2.polylines(img, [self.to_px(pts[a:b])], False, rgb, thick, cv2.LINE_AA, 4)

    def _draw(self, img: Image, track: Track) -> None:
        half = track.width / 2
        left = track.offset_polyline(half)
        right = track.offset_polyline(-half)
        n = track.n
        quads = [np.stack([left[i], left[(i + 1) % n], right[(i + 1) % n], right[i]])
                 for i in range(n)]
        cv2.fillPoly(img, [self.to_px(q) for q in quads], ROAD_RGB, cv2.LINE_AA, 4)
        # transverse stripes every 20 m: the speed cue on the road
        every = max(1, round(20.0 / track.ds_m))
        for i in range(0, n, every):
            seg = np.stack([left[i], right[i]])
            cv2.polylines(img, [self.to_px(seg)], False, STRIPE_RGB,
                          max(1, round(2.0 * self.ppm)), cv2.LINE_AA, 4)
        # kerbs: red/white blocks of 4 m along both edges
        block = max(1, round(4.0 / track.ds_m))
        for edge in (left, right):
            for i in range(0, n, block):
                seg = edge[[i, (i + block) % n]]
                rgb = KERB_RGB if (i // block) % 2 == 0 else EDGE_RGB
                cv2.polylines(img, [self.to_px(seg)], False, rgb,
                              max(1, round(0.6 * self.ppm)), cv2.LINE_AA, 4)
        # start/finish line
        cv2.polylines(img, [self.to_px(np.stack([left[0], right[0]]))], False, EDGE_RGB,
                      max(1, round(1.0 * self.ppm)), cv2.LINE_AA, 4)
        for wall in track.wall_polylines():
            self._poly(img, wall, WALL_RGB, 1.0)


class ViewRenderer:
    """Car-centred, heading-up views of a ``TrackImage``.

    Args:
        image: the pre-rendered track.
        size: (height, width) of the view in pixels.
        view_m: width of the view in metres.
        car_row_frac: where the car sits, as a fraction of the height from the top (more road
            ahead than behind when above 0.5).
        car: the car's numbers, for the sprite's size.
    """

    def __init__(self, image: TrackImage, size: tuple[int, int], view_m: float,
                 car_row_frac: float, car: CarSpec) -> None:
        self.image = image
        self.height, self.width = size
        self.ppm_view = self.width / view_m
        self.u0 = self.width / 2.0
        self.v0 = self.height * car_row_frac
        self._ratio = image.ppm / self.ppm_view
        self._out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._out_rgba = np.empty((self.height, self.width, 4), dtype=np.uint8)
        mask, sprite = self._car_sprite(car)
        # the sprite's bounding box: a masked copy of it is cheaper than indexing the whole view
        rows, cols = np.nonzero(mask)
        self._box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
        self._box_mask = mask[self._box][..., None]  # (h, w, 1) bool
        self._box_rgb = sprite[self._box]  # (h, w, 3) uint8

    def _car_sprite(self, car: CarSpec) -> tuple[NDArray[np.bool_], Image]:
        """The car's pixels in the view: a (height, width) bool mask and the full-size
        (height, width, 3) uint8 canvas they are painted on."""
        canvas = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        mask = np.zeros((self.height, self.width), dtype=np.uint8)
        half_w = car.width_m / 2 * self.ppm_view
        front = car.length_m / 2 * self.ppm_view
        u0, v0 = self.u0, self.v0
        corners = np.array([[u0 - half_w, v0 - front], [u0 + half_w, v0 - front],
                            [u0 + half_w, v0 + front], [u0 - half_w, v0 + front]])
        pts = np.round(corners * 16).astype(np.int32)
        cv2.fillPoly(canvas, [pts], CAR_RGB, cv2.LINE_8, 4)
        cv2.fillPoly(mask, [pts], 1, cv2.LINE_8, 4)
        nose = corners.copy()
        nose[2:, 1] = self.v0 - front * 0.55
        cv2.fillPoly(canvas, [np.round(nose * 16).astype(np.int32)], CAR_NOSE_RGB, cv2.LINE_8, 4)
        m = mask.astype(bool)
        if not m.any():  # a tiny view: at least one pixel marks the car
            m[int(self.v0), int(self.u0)] = True
            canvas[int(self.v0), int(self.u0)] = CAR_RGB
        return m, canvas

    def matrix(self, x_m: float, y_m: float, heading_rad: float) -> NDArray[np.float64]:
        """The 2x3 map from view pixels (col, row) to track-image pixels (col, row)."""
        img, r = self.image, self._ratio
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        const_col = img.ppm * (x_m - img.x_min) + r * (c * self.v0 - s * self.u0)
        const_row = img.ppm * (img.y_max - y_m) - r * (s * self.v0 + c * self.u0)
        return np.array([[r * s, -r * c, const_col], [r * c, r * s, const_row]])

    def render(self, x_m: float, y_m: float, heading_rad: float,
               out: Image | None = None) -> Image:
        """A (height, width, 3) uint8 view of the car at ``(x_m, y_m)`` m heading
        ``heading_rad``, written into ``out`` (a C-contiguous array of that shape) when given,
        else into a buffer that the next call reuses; returns the array written."""
        dst = self._out if out is None else out
        cv2.warpAffine(self.image.rgba, self.matrix(x_m, y_m, heading_rad),
                       (self.width, self.height), dst=self._out_rgba,
                       flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=(*GRASS_RGB, 255))
        cv2.cvtColor(self._out_rgba, cv2.COLOR_RGBA2RGB, dst=dst)
        np.copyto(dst[self._box], self._box_rgb, where=self._box_mask)
        return dst
