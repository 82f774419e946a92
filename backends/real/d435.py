"""What the rehearsal takes from an Intel RealSense D435's data sheet: its factory intrinsics
per profile and where its depth imager sits beside the colour camera. No driver import, so
that backends/real/config.py checks a rehearsal's profile with it before anything starts."""

from __future__ import annotations

from flatten.hal import Intrinsics

# A D435's factory intrinsics per profile (fx, fy, ppx, ppy; colour reports no distortion).
D435_COLOUR = {(1280, 720): (912.4, 911.9, 645.7, 367.2), (848, 480): (608.3, 607.9, 430.5, 244.8),
               (640, 480): (608.3, 607.9, 325.1, 244.8)}
D435_DEPTH = {(1280, 720): (642.9, 642.9, 641.2, 358.6), (848, 480): (428.6, 428.6, 424.1, 239.1),
              (640, 480): (385.7, 385.7, 320.7, 239.1)}
DEPTH_IN_COLOUR_M = (0.0147, 0.0001, 0.0003)  # the left imager seen from the colour camera


def d435_intrinsics(width: int, height: int) -> tuple[Intrinsics, Intrinsics]:
    """Colour and depth intrinsics of a D435 at width x height (backend.camera's), or a
    one-line ValueError naming the profiles the rehearsal knows."""
    size = (width, height)
    if size not in D435_COLOUR:
        known = ", ".join(f"{w}x{h}" for w, h in D435_COLOUR)
        raise ValueError(f"the rehearsal camera has the D435 profiles {known}; got backend.camera.width x height "
                         f"{width}x{height}")
    colour, depth = (Intrinsics(width, height, *table[size]) for table in (D435_COLOUR, D435_DEPTH))
    return colour, depth
