# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless batch export: many jewels, in parallel worker processes, each with its own ``bpy``.

A *job* is one input file: a jewel file (``.json``/``.toml``: one jewel) or a ``.blend`` (every
jewel root in it). Jewel files are read and validated in the parent first (no Blender needed),
so a bad file fails at once with its reason and starts no worker. Workers are started once and
each keeps its ``bpy`` for the jobs it is given (the import and factory reset cost about a
second); every job starts from an empty factory scene. A failing jewel never stops the others.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from ..domain.errors import JewelError

CONFIG_SUFFIXES = (".json", ".toml")
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
BLEND_SUFFIXES = (".blend",)


@dataclass
class Job:
    source: str
    """The input file."""
    kind: str
    """``config`` or ``blend``."""
    name: str = ""
    """The jewel's name (configs; a .blend's jewels are named by the worker)."""
    collection: str = ""
    """``.blend``: export the objects of this collection as one model of one's own (named
    after it); empty: every jewel root in the file, or, if it has none, all its mesh objects
    (named after the file)."""
    cost: float = 1.0
    """Rough relative export time, to start the longest jobs first."""


@dataclass
class Outcome:
    source: str
    name: str
    ok: bool
    error: str = ""
    user_error: bool = False
    """True for a :class:`JewelError` (a mistake in the input), False for an unexpected one."""
    paths: list[str] = field(default_factory=list)
    seconds: float = 0.0
    log: list[str] = field(default_factory=list)


@contextlib.contextmanager
def prints_on_stderr():
    """Blender prints on file descriptor 1 while it exports in this process: for the duration,
    descriptor 1 is stderr, so that stdout carries only a command's results."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _cost(cfg) -> float:
    """Rough relative export time of a jewel: parts, and much more for rows of stones."""
    from ..domain.config import ROW_KINDS

    return float(len(cfg.parts) + sum(8 for p in cfg.parts if p.kind in ROW_KINDS))


def plan(sources, collection: str = "") -> tuple[list[Job], list[Outcome]]:
    """Jobs for the inputs and the inputs that fail before any Blender work (reason given)."""
    from ..domain import config
    from . import gltf

    jobs, failed, names = [], [], {}
    for src in map(str, sources):
        suffix = Path(src).suffix.lower()
        try:
            if suffix in BLEND_SUFFIXES:
                if not Path(src).is_file():
                    raise JewelError("input", src, "an existing .blend file")
                jobs.append(Job(src, "blend", collection=collection,
                                cost=max(1.0, Path(src).stat().st_size / 1e5)))
                continue
            if collection:
                raise JewelError("--collection", collection, "only .blend inputs with --collection")
            if suffix not in CONFIG_SUFFIXES:
                raise JewelError("input", src, "a jewel file (.json/.toml) or a .blend")
            cfg = config.load(src)
            gltf.parse_variants(cfg.options.get("variants"), cfg)
            if cfg.name in names:
                raise JewelError("name", cfg.name, f"a jewel name not used by {names[cfg.name]} "
                                 "in the same batch (its outputs would overwrite each other)")
            names[cfg.name] = src
            jobs.append(Job(src, "config", cfg.name, cost=_cost(cfg)))
        except JewelError as err:
            failed.append(Outcome(src, Path(src).stem, False, str(err), True))
    return jobs, failed


# --- worker side ----------------------------------------------------------------------------
_SESSION = None


def _session():
    global _SESSION
    if _SESSION is None:
        os.environ.setdefault("PYTHONHASHSEED", "0")
        from ..session import blender_session

        _SESSION = blender_session()
    return _SESSION


def run_job(job: Job, out_dir: str, fmt: str, xml: bool = False) -> list[Outcome]:
    """Export one job in this process (its ``bpy``); never raises. ``xml``: also write
    ``NAME.passgraph.xml``."""
    t0 = time.perf_counter()
    try:
        bpy = _session()
        from ..addon import scene
        from ..domain import config
        from . import gltf

        if job.kind == "config":
            bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
            scene.clear_caches()
            cfg = config.load(job.source)
            root = scene.create_jewel(cfg, source_file=job.source)
            roots = [(root, cfg.options.get("variants"))]
        else:
            bpy.ops.wm.open_mainfile(filepath=job.source, load_ui=False)
            scene.clear_caches()
            roots = [(o, None) for o in sorted(bpy.data.objects, key=lambda o: o.name)
                     if o.jewel.is_jewel and o.parent is None]
            if job.collection or not roots:
                return [_export_own(job, out_dir, fmt, t0, xml)]
    except JewelError as err:
        return [Outcome(job.source, job.name or Path(job.source).stem, False, str(err), True,
                        seconds=time.perf_counter() - t0)]
    except Exception as err:  # noqa: BLE001 - reported, the batch goes on
        return [Outcome(job.source, job.name or Path(job.source).stem, False, _unexpected(err),
                        seconds=time.perf_counter() - t0)]
    outcomes = []
    for root, variants in roots:
        t1 = time.perf_counter()
        name = root.name
        try:
            result = gltf.export_jewel(root, out_dir, fmt, variants=variants, xml=xml)
            outcomes.append(Outcome(job.source, result.name, True,
                                    paths=[str(p) for p in result.paths],
                                    seconds=time.perf_counter() - (t0 if len(roots) == 1 else t1),
                                    log=result.log))
        except JewelError as err:
            outcomes.append(Outcome(job.source, name, False, str(err), True,
                                    seconds=time.perf_counter() - t1))
        except Exception as err:  # noqa: BLE001
            outcomes.append(Outcome(job.source, name, False, _unexpected(err),
                                    seconds=time.perf_counter() - t1))
    return outcomes


def _export_own(job: Job, out_dir: str, fmt: str, t0: float, xml: bool = False) -> Outcome:
    """A .blend's own objects (not jewels of the extension): the named collection's, or all
    mesh objects of the file, as one model (:mod:`.selection`)."""
    import bpy

    from . import selection

    stem = Path(job.source).stem
    try:
        if job.collection:
            coll = bpy.data.collections.get(job.collection)
            if coll is None:
                raise JewelError("--collection", job.collection,
                                 f"a collection of {Path(job.source).name} (it has "
                                 f"{sorted(c.name for c in bpy.data.collections) or 'none'})")
            objects, name = list(coll.all_objects), job.collection
        else:
            objects = [o for o in bpy.data.objects if o.type in {"MESH", "EMPTY"}]
            name = stem
            if not any(o.type == "MESH" for o in objects):
                raise JewelError("input", job.source, "a .blend holding jewels or mesh objects")
        name = "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "model"
        result = selection.export_selection(objects, out_dir, name, fmt, xml=xml)
        return Outcome(job.source, result.name, True, paths=[str(p) for p in result.paths],
                       seconds=time.perf_counter() - t0, log=result.log)
    except JewelError as err:
        return Outcome(job.source, job.collection or stem, False, str(err), True,
                       seconds=time.perf_counter() - t0)
    except Exception as err:  # noqa: BLE001
        return Outcome(job.source, job.collection or stem, False, _unexpected(err),
                       seconds=time.perf_counter() - t0)


def _unexpected(err: BaseException) -> str:
    tb = traceback.extract_tb(err.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(err).__name__}: {err}{where}"


def _warm_quietly() -> None:
    # Blender and the exporter print on file descriptor 1: a worker's stdout goes to stderr,
    # the parent's stdout is for results.
    os.dup2(2, 1)
    try:
        _session()
        # what every first job would import or load (the exporter, scipy for the
        # decomposition, the catalogues): done while the parent still reads the inputs
        import io_scene_gltf2.blender.exp.export  # noqa: F401
        import scipy.sparse.csgraph  # noqa: F401
        import scipy.spatial  # noqa: F401

        from ..addon import scene  # noqa: F401
        from ..domain import catalogue, report, weights  # noqa: F401
        from . import gltf, selection  # noqa: F401

        catalogue.metals()
        catalogue.stones()
    except Exception:  # noqa: BLE001 - the job reports it
        pass


def _run_packed(args):
    job = args[0]
    return job, run_job(*args)


# --- parent side ----------------------------------------------------------------------------
def _start_pool(workers: int):
    """``workers`` spawned processes, each warming its ``bpy`` at once (:func:`_warm_quietly`)
    and then taking jobs one at a time until the batch ends."""
    import multiprocessing

    # multiprocessing.Pool, not ProcessPoolExecutor: a bpy worker does not always exit by
    # itself at shutdown, Pool.terminate() ends it once every job is done.
    ctx = multiprocessing.get_context("spawn")
    # one thread per worker for numpy's BLAS/OpenMP (read when a worker imports numpy): the
    # workers already use every core, more threads only spin and contend
    saved = {k: os.environ.get(k) for k in _THREAD_VARIABLES}
    os.environ.update({k: "1" for k in _THREAD_VARIABLES})
    try:
        return ctx.Pool(workers, initializer=_warm_quietly)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def export_all(sources, out_dir, fmt: str = "glb", jobs: int = 0, progress=None,
               collection: str = "", xml: bool = False) -> list[Outcome]:
    """Export every jewel of ``sources`` into ``out_dir``; returns one outcome per jewel (input
    order). ``jobs``: worker processes (0: one per CPU, at most one per job; 1: in this
    process). ``progress(done, total, outcome)`` is called as each jewel finishes.
    ``collection``: for .blend inputs, the collection whose objects are exported as one model.
    ``xml``: also write each jewel's ``NAME.passgraph.xml``.

    With several workers, they are started *before* the inputs are read and checked, so that
    their Blender start (about a second each) overlaps the parent's own work; the longest jobs
    go first."""
    sources = [str(s) for s in sources]
    workers = jobs if jobs > 0 else (os.cpu_count() or 1)
    workers = max(1, min(workers, len(sources)))
    pool = _start_pool(workers) if workers > 1 else None
    try:
        return _export_all(sources, str(out_dir), fmt, pool, workers, progress, collection, xml)
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()


def _export_all(sources, out_dir, fmt, pool, workers, progress, collection,
                xml=False) -> list[Outcome]:
    planned, failed = plan(sources, collection)
    total = len(planned) + len(failed)
    done = 0
    results: dict[int, list[Outcome]] = {}
    order = {s: i for i, s in enumerate(sources)}

    def report(outs):
        nonlocal done
        for o in outs:
            done += 1
            if progress:
                progress(done, total, o)

    for o in failed:
        results.setdefault(order[o.source], []).append(o)
        report([o])
    if not planned:
        return [o for i in sorted(results) for o in results[i]]
    if pool is None:
        for job in planned:
            outs = run_job(job, out_dir, fmt, xml)
            results[order[job.source]] = outs
            report(outs)
    else:
        # the longest jobs first (stable for equal cost), so that no worker is left with one
        # long jewel at the end; one job per message (chunksize 1) keeps the workers balanced
        longest_first = sorted(planned, key=lambda j: -j.cost)
        for job, outs in pool.imap_unordered(_run_packed,
                                             [(j, out_dir, fmt, xml) for j in longest_first]):
            results[order[job.source]] = outs
            report(outs)
    return [o for i in sorted(results) for o in results[i]]
