# SPDX-License-Identifier: GPL-3.0-or-later
"""The decomposition itself (:func:`decompose`): what each part needs, which part reads which
other part's output, how mutual dependencies are resolved (merged, or an impostor), and the
order and batches of the units."""

from __future__ import annotations

import heapq

import numpy as np

from .geometry import _candidate_pairs, _contained, _instance_groups, _Projected, _tested_pairs, view_directions
from .model import Decomposition, LogEntry, Scene, Unit, _check_finite, _check_scene, classify


def decompose(scene: Scene) -> Decomposition:
    """Classify the parts, find who must read whom over the range of directions, resolve
    mutual dependencies, group into branches.

    * ``A`` depends on ``B`` if ``A`` transmits light (refractive) and, for some direction in
      the range, ``B`` overlaps ``A`` on screen and lies behind it. Opaque and reflective parts
      read no other part (their look depends on the cube map only).
    * Mutual dependencies (strongly connected components of that relation, which needs two
      transmissive parts each seen through the other) would need ray tracing. Rule ``merge``
      (default): the parts of a component are drawn in one pass with the depth buffer, each
      refracting only what lies behind the whole component. Rule ``impostor``: inside a
      component, a part reads the parts farther along the view axis in the current frame and
      the nearer ones from the previous frame's output (one frame late). Logged per component.
    * Identical instances (:attr:`Part.instance_of`, a pave's stones) under the ``merge`` rule
      are searched among neighbours first: when those already join them into one cycle, the
      other pairs inside the group are skipped (see :func:`_tested_pairs`); the work then grows
      linearly with the number of stones.
    * Jewels whose bounds are farther apart than ``jewel_distance_mm`` are never tested
      against each other. Each jewel is its own branch; jewels that depend on each other
      (close, overlapping, one seen through the other) share a branch, which is logged.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    _check_scene(scene)
    opts = scene.options
    log: list[LogEntry] = []
    hidden = sorted(p.id for p in scene.parts if not p.visible)
    if hidden:
        log.append(LogEntry("invisible", tuple(hidden), "not visible: no pass draws it"))
    parts = sorted((p for p in scene.parts if p.visible), key=lambda p: p.id)
    d, u, v, alpha = view_directions(opts.view)
    n = len(parts)
    ids = [p.id for p in parts]
    shading = {p.id: classify(p.material) for p in parts}
    jewel_of = {p.id: p.jewel for p in parts}
    role_of = {p.id: p.role for p in parts}
    if n == 0:
        _check_finite(scene, None)
        empty = np.zeros(0, dtype=np.int64)
        return Decomposition([], shading, ([], empty, empty, empty.astype(bool)), {}, log, opts, d, jewel_of, role_of)
    proj = _Projected(parts, d, u, v)
    _check_finite(scene, proj)

    # Interaction clusters: jewels whose bounds are within the distance threshold.
    jewels = sorted({p.jewel for p in parts})
    jindex = {j: i for i, j in enumerate(jewels)}
    part_jewel = np.array([jindex[p.jewel] for p in parts])
    jb = np.stack(
        [
            np.stack([proj.bounds[part_jewel == i, 0].min(0), proj.bounds[part_jewel == i, 1].max(0)])
            for i in range(len(jewels))
        ]
    )
    gap = np.maximum(0.0, np.maximum(jb[None, :, 0] - jb[:, None, 1], jb[:, None, 0] - jb[None, :, 1]))
    near = np.linalg.norm(gap, axis=2) <= opts.jewel_distance_mm
    n_cl, cluster_of_jewel = _components(near)
    far_pairs = [
        (jewels[i], jewels[k])
        for i in range(len(jewels))
        for k in range(i + 1, len(jewels))
        if cluster_of_jewel[i] != cluster_of_jewel[k]
    ]
    if far_pairs and len(far_pairs) <= 64:
        for ja, jk in far_pairs:
            log.append(
                LogEntry("distant_jewels", (ja, jk), f"farther apart than {opts.jewel_distance_mm:g} mm: not tested")
            )
    elif far_pairs:
        log.append(
            LogEntry(
                "distant_jewels",
                tuple(jewels),
                f"{len(far_pairs)} jewel pairs farther apart than " f"{opts.jewel_distance_mm:g} mm: not tested",
            )
        )

    refr = np.array([shading[i] == "refractive" for i in ids])
    group_of = _instance_groups(parts, refr, opts.cycle_rule)
    deferred: dict = {}
    pair_list = []
    for c in range(n_cl):
        members = np.flatnonzero(cluster_of_jewel[part_jewel] == c)
        pair_list.append(_candidate_pairs(proj, members, opts.view, group_of, deferred))
    pairs = np.concatenate(pair_list) if pair_list else np.zeros((0, 2), dtype=np.int64)
    pairs, (b_behind_a, a_behind_b, a_in_b, b_in_a, pad) = _tested_pairs(
        proj, parts, pairs, d, alpha, refr, group_of, deferred, log
    )
    src = np.concatenate([pairs[b_behind_a, 0], pairs[a_behind_b, 1]])
    dst = np.concatenate([pairs[b_behind_a, 1], pairs[a_behind_b, 0]])
    dep_mask = refr[src]
    dsrc, ddst = src[dep_mask], dst[dep_mask]

    # Edge against the video: inside a convex part's silhouette for every direction?
    video_edge = np.ones(n, dtype=bool)
    convex = np.array([p.geometry.convex for p in parts])
    for mask, inner_col, outer_col in ((a_in_b, 0, 1), (b_in_a, 1, 0)):
        sel = np.flatnonzero(mask & convex[pairs[:, outer_col]])
        for m in sel.tolist():
            inner, outer = int(pairs[m, inner_col]), int(pairs[m, outer_col])
            if video_edge[inner] and _contained(proj, inner, outer, float(pad[m])):
                video_edge[inner] = False
    inside = [ids[i] for i in np.flatnonzero(~video_edge)]
    if inside:
        log.append(
            LogEntry(
                "inside_silhouette",
                tuple(inside),
                "silhouette inside a convex part's for every direction: " "no edge against the video",
            )
        )

    # Mutual dependencies.
    graph = coo_matrix((np.ones(len(dsrc)), (dsrc, ddst)), shape=(n, n)).tocsr()
    _, comp = connected_components(graph, directed=True, connection="strong")
    comp_members: dict[int, list[int]] = {}
    for i, c in enumerate(comp.tolist()):
        comp_members.setdefault(c, []).append(i)
    depth = -proj.centre[:, 1]  # along the view axis -Y: larger = farther
    cycles = sorted((sorted(m) for m in comp_members.values() if len(m) > 1), key=lambda m: m[0])
    unit_of = np.arange(n)
    cut = np.zeros(len(dsrc), dtype=bool)
    rank_of = np.empty(n, dtype=np.int64)  # farther first, then by id (ids are sorted)
    rank_of[np.lexsort((np.arange(n), -depth))] = np.arange(n)
    for members in cycles:
        names = tuple(ids[i] for i in members)
        if opts.cycle_rule == "merge":
            unit_of[members] = members[0]
            log.append(
                LogEntry(
                    "cycle_merge",
                    names,
                    f"{len(members)} parts seen through each other: drawn in one pass "
                    "with the depth buffer, refracting only what lies behind them all",
                )
            )
        else:
            here = (comp[dsrc] == comp[members[0]]) & (comp[ddst] == comp[members[0]]) & (rank_of[ddst] > rank_of[dsrc])
            cut |= here
            cuts = sorted((ids[s], ids[t]) for s, t in zip(dsrc[here].tolist(), ddst[here].tolist()))
            shown = ", ".join(f"{s}<-{t}" for s, t in cuts[:32]) + (", ..." if len(cuts) > 32 else "")
            log.append(
                LogEntry(
                    "cycle_impostor",
                    names,
                    f"{len(cuts)} dependencies read from the previous frame " f"(reader<-nearer part): {shown}",
                )
            )

    # Units.
    order_idx = np.argsort(unit_of, kind="stable")
    bounds_idx = np.flatnonzero(np.diff(unit_of[order_idx])) + 1
    groups = (sorted(int(i) for i in g) for g in np.split(order_idx, bounds_idx))
    members_of = {m[0]: m for m in groups}  # keyed by the unit's representative part
    rank = {"opaque": 0, "reflective": 1, "refractive": 2}
    name_of = {}
    for uidx, mem in members_of.items():
        name_of[uidx] = ids[mem[0]] if len(mem) == 1 else f"merged:{ids[mem[0]]}:{len(mem)}"
    reads: dict[int, set[int]] = {uidx: set() for uidx in members_of}
    reads_prev: dict[int, set[int]] = {uidx: set() for uidx in members_of}
    us_all, ut_all = unit_of[dsrc], unit_of[ddst]
    for is_cut, target in ((False, reads), (True, reads_prev)):
        sel = (cut == is_cut) & (us_all != ut_all)
        for us, ut in _unique_pairs(us_all[sel], ut_all[sel], n).tolist():
            target[us].add(ut)
    # Branches: one per jewel, joined where a dependency crosses jewels.
    ju, jv = part_jewel[dsrc], part_jewel[ddst]
    _, jbranch = _components(coo_matrix((np.ones(len(ju)), (ju, jv)), shape=(len(jewels),) * 2))
    branch_jewels: dict[int, list[str]] = {}
    for i, b in enumerate(jbranch.tolist()):
        branch_jewels.setdefault(b, []).append(jewels[i])
    branch_name = {}
    branches: dict[str, tuple[str, ...]] = {}
    for b, js in branch_jewels.items():
        name = "+".join(js)
        branch_name[b] = name
        branches[name] = tuple(js)
        if len(js) > 1:
            log.append(LogEntry("jewels_interact", tuple(js), "close and seen through each other: one branch"))
    # (a merged unit never spans branches: its parts depend on each other)

    units_by_idx = {}
    for uidx, mem in members_of.items():
        sh = max((shading[ids[i]] for i in mem), key=rank.__getitem__)
        units_by_idx[uidx] = Unit(
            id=name_of[uidx],
            parts=tuple(ids[i] for i in mem),
            branch=branch_name[int(jbranch[part_jewel[mem[0]]])],
            shading=sh,
            dispersive=any(parts[i].material.dispersive for i in mem if shading[ids[i]] == "refractive"),
            reads=(),
            reads_previous=(),
            video_edge=bool(video_edge[mem].any()),
            casts_shadow=any(parts[i].casts_shadow for i in mem),
            depth=float(depth[mem].mean()),
        )
    trial: list[LogEntry] = []
    units = _order_units(units_by_idx, reads, reads_prev, name_of, unit_of, src, dst, bool(opts.batch), trial)
    samplers = 1 + 2 * len(units)  # video + colour and blurred mask per layer (upper bound)
    if opts.batch is None and samplers > opts.composite_samplers:
        trial = []
        units = _order_units(units_by_idx, reads, reads_prev, name_of, unit_of, src, dst, True, trial)
        log.append(
            LogEntry(
                "sampler_budget",
                (),
                f"up to {samplers} textures for the composition " f"(budget {opts.composite_samplers}): units batched",
            )
        )
    log.extend(trial)
    samplers = 1 + 2 * len(units)
    if samplers > opts.composite_samplers:
        log.append(
            LogEntry(
                "sampler_budget_exceeded",
                (),
                f"the composition may read up to "
                f"{samplers} textures (budget {opts.composite_samplers}): the runtime "
                "must compose in several passes",
            )
        )
    return Decomposition(
        units=units,
        shading=shading,
        edges=(ids, src, dst, dep_mask),
        branches=dict(sorted(branches.items())),
        log=log,
        options=opts,
        directions=d,
        jewel_of=jewel_of,
        role_of=role_of,
        stats={
            "parts": n,
            "directions": len(d),
            "candidate_pairs": len(pairs),
            "behind_relations": int(len(src)),
            "dependencies": int(len(dsrc)),
            "units": len(units),
        },
    )


def _components(graph) -> tuple[int, np.ndarray]:
    """Connected components of an undirected graph on jewels (scipy's; one jewel, the usual
    export, is its own: scipy spends 0.2 ms checking a 1x1 graph)."""
    from scipy.sparse.csgraph import connected_components

    if graph.shape[0] == 1:
        return 1, np.zeros(1, dtype=np.int32)
    return connected_components(graph, directed=False)


def _unique_pairs(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Sorted unique rows of (a, b), entries in [0, n)."""
    keys = np.unique(a.astype(np.int64) * n + b)
    return np.stack([keys // n, keys % n], 1)


def _order_units(units_by_idx, reads, reads_prev, name_of, unit_of, src, dst, batch, log):
    """Order the units for rendering and composition, find mutual occlusions, batch.

    Constraints: a unit comes after every unit it reads; a unit comes after every unit that
    lies behind it (composition back to front), except inside a group of units occluding each
    other mutually (strongly connected under "behind"), which get a ``depth_group`` and are
    ordered per pixel by the composition. Ties: farther first, then by id (with ``batch``:
    lower level first, so that units that can share a pass are consecutive).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    keys = sorted(units_by_idx)
    pos = {u: i for i, u in enumerate(keys)}
    m = len(keys)
    pos_arr = np.full(len(unit_of), -1, dtype=np.int64)
    pos_arr[keys] = np.arange(m)
    us, ut = pos_arr[unit_of[src]], pos_arr[unit_of[dst]]  # ut lies behind us
    diff = us != ut
    occ = _unique_pairs(ut[diff], us[diff], m)
    dep = np.array([(pos[r], pos[u]) for u, rs in reads.items() for r in rs], dtype=np.int64).reshape(-1, 2)
    both = np.concatenate([occ, dep])
    graph = coo_matrix((np.ones(len(both)), (both[:, 0], both[:, 1])), shape=(m, m)).tocsr()
    _, scc = connected_components(graph, directed=True, connection="strong")
    sizes = np.bincount(scc, minlength=m)
    keep = scc[occ[:, 0]] != scc[occ[:, 1]] if len(occ) else np.zeros(0, dtype=bool)
    edges = np.concatenate([occ[keep], dep])
    # levels (longest read chain), peeling the read graph layer by layer (vectorised Kahn)
    lv = np.zeros(m, dtype=np.int64)
    dep_in = np.bincount(dep[:, 1], minlength=m) if len(dep) else np.zeros(m, dtype=np.int64)
    dep_start, dep_target = _adjacency(dep, m)  # dep holds no duplicates (from sets)
    frontier = np.flatnonzero(dep_in == 0)
    remaining = dep_in.copy()
    depth_now = 0
    while len(frontier):
        lv[frontier] = depth_now
        lens = dep_start[frontier + 1] - dep_start[frontier]
        hit = dep_target[np.repeat(dep_start[frontier] - (np.cumsum(lens) - lens), lens) + np.arange(int(lens.sum()))]
        np.subtract.at(remaining, hit, 1)
        frontier = np.unique(hit[remaining[hit] == 0])
        depth_now += 1
    level = {u: int(lv[i]) for i, u in enumerate(keys)}
    starts, targets = _adjacency(edges, m)
    starts, targets = starts.tolist(), targets.tolist()
    after = {i: targets[starts[i] : starts[i + 1]] for i in range(m)}
    indeg = np.bincount(edges[:, 1], minlength=m).tolist() if len(edges) else [0] * m

    def key(i):
        u = units_by_idx[keys[i]]
        return ((level[keys[i]],) if batch else ()) + (-u.depth, u.id, i)

    heap = [key(i) for i in range(m) if indeg[i] == 0]
    heapq.heapify(heap)
    ordered = []
    while heap:
        i = heapq.heappop(heap)[-1]
        ordered.append(i)
        for y in after[i]:
            indeg[y] -= 1
            if indeg[y] == 0:
                heapq.heappush(heap, key(y))
    if len(ordered) != m:  # pragma: no cover - constraints are acyclic by construction
        raise AssertionError("ordering constraints left a cycle")
    groups: dict[int, int] = {}
    units = []
    for i in ordered:
        u = units_by_idx[keys[i]]
        u.reads = tuple(sorted(name_of[r] for r in reads[keys[i]]))
        u.reads_previous = tuple(sorted(name_of[r] for r in reads_prev[keys[i]]))
        u.level = level[keys[i]]
        if sizes[scc[i]] > 1:
            u.depth_group = groups.setdefault(int(scc[i]), len(groups))
        units.append(u)
    for g in range(len(groups)):
        members = tuple(p for u in units if u.depth_group == g for p in u.parts)
        log.append(
            LogEntry(
                "mutual_occlusion",
                members,
                f"{len(members)} parts each in front of another for some direction: "
                "their colour passes write depth, the composition orders them per "
                f"pixel (depth group {g})",
            )
        )
    if batch:
        units = _batch(units, log)
    return units


def _adjacency(edges: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Edges (e, 2) on nodes 0..m-1 as adjacency lists: node i's targets are
    ``targets[starts[i]:starts[i + 1]]``, in the order the edges were given."""
    order = np.argsort(edges[:, 0], kind="stable")
    return np.searchsorted(edges[order, 0], np.arange(m + 1)), edges[order, 1]


def _batch(units: list[Unit], log) -> list[Unit]:
    """Merge runs of consecutive units with the same branch, shading, dispersion, level and
    depth group: none reads another (same level), so one pass with the depth buffer draws them."""
    runs: list[list[Unit]] = []
    for u in units:
        last = runs[-1][-1] if runs else None
        if last is not None and (last.branch, last.shading, last.dispersive, last.level, last.depth_group) == (
            u.branch,
            u.shading,
            u.dispersive,
            u.level,
            u.depth_group,
        ):
            runs[-1].append(u)
        else:
            runs.append([u])
    new_id = {}
    for run in runs:
        name = run[0].id if len(run) == 1 else f"batch:{run[0].id}:{len(run)}"
        for u in run:
            new_id[u.id] = name
    out = []
    for run in runs:
        if len(run) == 1:
            u = run[0]
            u.reads = tuple(sorted({new_id[r] for r in u.reads}))
            u.reads_previous = tuple(sorted({new_id[r] for r in u.reads_previous}))
            out.append(u)
            continue
        parts = tuple(p for u in run for p in u.parts)
        out.append(
            Unit(
                id=new_id[run[0].id],
                parts=parts,
                branch=run[0].branch,
                shading=run[0].shading,
                dispersive=run[0].dispersive,
                reads=tuple(sorted({new_id[r] for u in run for r in u.reads})),
                reads_previous=tuple(sorted({new_id[r] for u in run for r in u.reads_previous})),
                video_edge=any(u.video_edge for u in run),
                casts_shadow=any(u.casts_shadow for u in run),
                depth=float(np.mean([u.depth for u in run])),
                level=run[0].level,
                depth_group=run[0].depth_group,
            )
        )
        log.append(
            LogEntry(
                "batched", tuple(u.id for u in run), f"{len(run)} units of one level and shading drawn in one pass"
            )
        )
    return out
