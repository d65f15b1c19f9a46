# SPDX-License-Identifier: GPL-3.0-or-later
"""From built jewels (the authoring side) to a decomposition :class:`Scene`: hull points of the
parts' meshes and their materials through the caller's ``material_of``."""

from __future__ import annotations

import itertools
from collections import OrderedDict

import numpy as np

from .geometry import outer_points
from .model import ROLES, Part, Scene, SceneOptions, _geometry_of_rows


def hull_points(points: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of ``points`` (all of them if degenerate): the only
    points the geometry tests need."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= 8:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return points


_HULLS: OrderedDict = OrderedDict()
_HULLS_KEPT = 256


def _hull_of_mesh(mesh) -> tuple[np.ndarray, np.ndarray | None]:
    """(:func:`hull_points`, :func:`outer_points`) of ``mesh.vertices``, remembered for the
    very same vertex array (the build cache hands the same mesh to every export of an
    unchanged part; a rebuilt part has a new array), the last :data:`_HULLS_KEPT` meshes."""
    vertices = mesh.vertices
    key = id(vertices)
    hit = _HULLS.get(key)
    if hit is not None and hit[0] is vertices:
        _HULLS.move_to_end(key)
        return hit[1], hit[2]
    hull = hull_points(vertices)
    outer = outer_points(hull)
    if isinstance(vertices, np.ndarray):
        _HULLS[key] = (vertices, hull, outer)  # holds the array: its id is not reused
        while len(_HULLS) > _HULLS_KEPT:
            _HULLS.popitem(last=False)
    return hull, outer


def scene_from_built(
    jewels,
    material_of,
    options: SceneOptions | None = None,
    to_mirror=None,
    node_id: str = "{jewel}/{part}",
    instance_id: str = "{jewel}/{part}#{k:04d}",
) -> Scene:
    """A :class:`Scene` from built jewels (duck-typed on :class:`~.build.BuiltJewel`:
    ``config.name`` and ``parts``, each with ``id``, ``role``, ``material``, ``mesh.vertices``,
    ``instances`` and ``world_matrices()``).

    ``material_of(built_part) -> Material`` maps the catalogue onto what the decomposition needs.
    ``to_mirror`` is the 4x4 matrix from the jewel's frame to the mirror frame of this module
    (how the jewel is worn: e.g. a brooch modelled with its front towards +Z is turned by
    ``Rx(-90 deg)`` so that it faces the camera at +Y); identity if None. Instanced parts (a
    pave's stones) give one part per instance, named by ``instance_id``; the hull of the
    instanced mesh is computed once. Stones are convex; metal parts are not assumed convex.
    """
    to_mirror = np.eye(4) if to_mirror is None else np.asarray(to_mirror, dtype=np.float64)
    parts = []
    for jewel in jewels if isinstance(jewels, (list, tuple)) else [jewels]:
        jid = jewel.config.name
        for bp in jewel.parts:
            hull, outer = _hull_of_mesh(bp.mesh)  # once per mesh, shared by its instances
            role = bp.role if bp.role in ROLES else "other"
            material = material_of(bp)
            mats = to_mirror[None] @ np.asarray(bp.world_matrices(), dtype=np.float64)
            single = getattr(bp, "instances", None) is None
            group = None if single else node_id.format(jewel=jid, part=bp.id)
            # every instance at once: (k, points, 3), and the bounds with them
            rot, shift = mats[:, :3, :3], mats[:, :3, 3, None]
            cols = rot @ hull.T + shift  # (k, 3, points): batched matmul, contiguous reductions
            bounds_all = np.stack([cols.min(axis=2), cols.max(axis=2)], axis=1)
            # contiguous once for all instances: each Geometry then takes its rows as they are
            # (a strided view per instance was copied by Geometry, 1000 small copies)
            pts_all = np.ascontiguousarray(cols.transpose(0, 2, 1))
            out_all = None if outer is None else np.ascontiguousarray((rot @ outer.T + shift).transpose(0, 2, 1))
            convex = role == "stone"
            part_id = bp.id
            outs = itertools.repeat(None) if out_all is None else out_all
            local = hull if outer is None else outer
            rotations, shifts = np.ascontiguousarray(rot), np.ascontiguousarray(shift[:, :, 0])
            for k, (pts, bnd, out) in enumerate(zip(pts_all, bounds_all, outs)):
                pid = (
                    node_id.format(jewel=jid, part=part_id)
                    if single
                    else instance_id.format(jewel=jid, part=part_id, k=k)
                )
                frame = None if single else (local, rotations, shifts, k)
                parts.append(
                    Part(pid, jid, role, material, _geometry_of_rows(pts, bnd, convex, out, frame), instance_of=group)
                )
    return Scene(parts, options or SceneOptions())
