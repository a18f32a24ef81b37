"""Write ``led_icosphere.obj``, the mesh the LED markers are drawn with.

Run ``python models/make_led_icosphere.py``.

A unit-radius icosphere: an icosahedron subdivided twice (320 triangles, 162 vertices), every
vertex projected onto the sphere and given its exact normal (the position itself), faces
wound counter-clockwise seen from outside. ``gripper.sdf`` scales it to the LED radius.

Why not a ``<sphere>``: Drake's renderers tessellate a sphere into about 5000 triangles, and the
five LEDs then cost RenderEngineVtk more than the rest of the scene (on a software OpenGL: 8.6
-> 5.6 ms per 300 x 300 image with this mesh). At the LEDs' 10-20 px image size the 320-face
silhouette moves a blob centroid by at most 0.13 px (benchmarks/README.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SUBDIVISIONS = 2
OUTPUT = Path(__file__).resolve().parent / "led_icosphere.obj"


def icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) unit vertices and (F, 3) 0-based triangles (counter-clockwise from outside)."""
    t = (1.0 + 5.0**0.5) / 2.0
    vertices = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
        (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    points = [np.asarray(v, dtype=float) / np.linalg.norm(v) for v in vertices]
    faces = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
        (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
        (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    for _ in range(subdivisions):
        midpoints: dict[tuple[int, int], int] = {}
        finer = []
        for a, b, c in faces:
            ab, bc, ca = (_midpoint(points, midpoints, i, j) for i, j in ((a, b), (b, c), (c, a)))
            finer += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = finer
    return np.array(points), np.array(faces)


def _midpoint(points: list, midpoints: dict, a: int, b: int) -> int:
    """Index of the unit vertex halfway between vertices a and b (added once per edge)."""
    key = (min(a, b), max(a, b))
    if key not in midpoints:
        m = points[a] + points[b]
        points.append(m / np.linalg.norm(m))
        midpoints[key] = len(points) - 1
    return midpoints[key]


def write_obj(path: Path, subdivisions: int = SUBDIVISIONS) -> None:
    """Write the icosphere as an OBJ with one normal per vertex."""
    v, f = icosphere(subdivisions)
    lines = [
        f"# Unit icosphere: icosahedron subdivided {subdivisions}x, {len(f)} faces "
        "(models/make_led_icosphere.py)."
    ]
    lines += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in v]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in v]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in f + 1]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    write_obj(OUTPUT)
    print(f"wrote {OUTPUT}")
