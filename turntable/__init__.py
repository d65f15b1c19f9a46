# SPDX-License-Identifier: GPL-3.0-or-later
"""Image-based jewels from turntable captures (Blender-free: numpy, OpenCV, scikit-image,
pymeshlab, xatlas; the Blender part is :mod:`.blender`). The capture folder: ``docs/capture.md``.

* :mod:`.capture` - the capture folder layout and ``manifest.json``; loading with clear errors.
* :mod:`.camera` - the rig's pose per view angle, projections.
* :mod:`.calibration` - intrinsics (chessboard / ChArUco or given), turntable extrinsics from the
  angles, refinement by silhouette mismatch.
* :mod:`.silhouettes` - segmentation against the known background (shadow/highlight aware).
* :mod:`.hull` - sub-pixel conservative carving (a signed-distance field), marching cubes,
  pymeshlab cleanup, xatlas atlas.
* :mod:`.textures` - every view projected into the atlas (a strip of per-view atlas tiles), and
  the captures themselves cropped into a strip with the hull's depth (the runtime's projective
  lookups).
* :mod:`.blending` - the two nearest capture angles, nearest / linear / Bezier blends, the
  no-geometry peer, a numpy novel-view renderer (hull warp + residual DIS optical flow).
* :mod:`.evaluate` - PSNR/SSIM, IoU, Chamfer, the exact visual hull of a true mesh.
* :mod:`.pipeline` - the stages with a progress callback. :mod:`.cli` - ``python -m jewel_mirror
  turntable``. :mod:`.export` - the image-based pass node and its pass graph (``image_based``
  pass, :mod:`jewel_mirror.domain.passgraph`).
* :mod:`.mirror_views` - a reconstruction's views drawn by the runtime mirror (headless
  Chromium) from the capture camera, for the benchmark and the tests.
* :mod:`.synthetic` - Blender-free synthetic captures for fast tests.
* :mod:`.blender` - the Blender part (bpy): the reconstruction as a Blender object and its glTF
  (:mod:`.blender.model`), the preview files (:mod:`.blender.preview`), Cycles ground-truth
  captures of the project's parametric jewels (:mod:`.blender.render_capture`).
"""
