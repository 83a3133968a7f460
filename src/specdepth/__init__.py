"""specdepth: correct and complete RGB-D depth on close-range shiny objects.

Conventions (the one place they are written down; README "Conventions" repeats them for users):

- Camera frame: OpenCV. x right, y down, z forward. Pixel (u, v) = (column, row); the centre of
  the top-left pixel is (0, 0).
- Depth: planar z in metres, float32 (H, W) in memory; 0 means "no depth" (never NaN in files).
  16-bit PNG on disk with a stated scale (default 0.001 m per unit); float EXR and .npy depth are
  metres as they stand.
- Normals: camera-frame unit vectors pointing towards the camera (n . ray < 0), float32 (H, W, 3).
  Stored as float32 EXR or .npy; PNG only for viewing, as (n + 1) / 2.
- Boundaries: probability that a pixel lies on a depth boundary, float32 (H, W) in [0, 1],
  1 = boundary.
- Intrinsics: see :mod:`specdepth.camera`.
"""

__version__ = "0.1.0"
