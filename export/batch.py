# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless batch export on Dask: many jewels, in worker processes each keeping one ``bpy``.

A *job* is one output file set: a jewel file (``.json``/``.toml``: one jewel, or one file of
its sweep, :mod:`jewel_mirror.domain.sweep`) or a ``.blend`` (every jewel root in it). Jewel
files are read and validated by the client first (no Blender needed), so a bad file fails at
once with its reason and starts no worker. The jobs run on a ``dask.distributed`` cluster: an
embedded ``LocalCluster`` of worker processes (one thread each) or a running scheduler whose
workers the user started (``dask worker ADDRESS``). Each worker process loads ``bpy`` once,
when it joins (:class:`BlenderWorker`, a worker plugin: about a second), and keeps it for all
its jobs; every job starts from an empty factory scene. The longest jobs go first (task
priority). A failing jewel never stops the others; a job whose worker died (killed, out of
memory) is run again on another worker or the worker's replacement (Dask's own retry of lost
tasks) and its outcome says so. Outputs are written atomically into the output folder by the
worker, or, where that folder is not the worker's (another machine without a shared folder),
returned to the client, which writes them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import shutil
import sys
import tempfile
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from distributed import WorkerPlugin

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
    data: dict | None = None
    """A config's jewel document (a sweep's file: the design with its geometry values), sent
    with the job: a worker need not see the input file."""
    variants: dict | None = None
    """A config's ``options.variants`` (a sweep's file: one per material combination)."""
    products: int = 1
    """How many products (sweep combinations) its file holds."""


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
    products: int = 1
    """Products (a sweep's combinations) in its file."""
    retried: bool = False
    """Its job was run again after the worker running it was lost."""
    skipped: bool = False
    """``resume``: its outputs were newer than its input, nothing was exported."""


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
    """Jobs for the inputs (a sweep: one per file of its products) and the inputs that fail
    before any Blender work (reason given)."""
    from ..domain import config, sweep
    from . import gltf

    jobs, failed, names = [], [], {}
    for src in map(str, sources):
        suffix = Path(src).suffix.lower()
        try:
            if suffix in BLEND_SUFFIXES:
                if not Path(src).is_file():
                    raise JewelError("input", src, "an existing .blend file")
                jobs.append(Job(src, "blend", collection=collection, cost=max(1.0, Path(src).stat().st_size / 1e5)))
                continue
            if collection:
                raise JewelError("--collection", collection, "only .blend inputs with --collection")
            if suffix not in CONFIG_SUFFIXES:
                raise JewelError("input", src, "a jewel file (.json/.toml) or a .blend")
            cfg, found = sweep.load(src)
            files = [None] if not cfg.sweep else found
            if not cfg.sweep:
                gltf.parse_variants(cfg.options.get("variants"), cfg)
            new = []
            for f in files:
                name = cfg.name if f is None else f.name
                if name in names:
                    raise JewelError(
                        "name",
                        name,
                        f"a jewel name not used by {names[name]} "
                        "in the same batch (its outputs would overwrite each other)",
                        src,
                    )
                if f is None:  # the document travels with the job: a worker need not see it
                    new.append(
                        Job(
                            src,
                            "config",
                            name,
                            cost=_cost(cfg),
                            data=config.to_dict(cfg),
                            variants=cfg.options.get("variants"),
                        )
                    )
                else:
                    gltf.parse_variants(f.variants, config.parse(f.data, src))
                    new.append(
                        Job(
                            src,
                            "config",
                            name,
                            cost=_cost(cfg),
                            data=f.data,
                            variants=f.variants,
                            products=len(f.products),
                        )
                    )
            names.update({j.name: src for j in new})
            jobs.extend(new)
        except JewelError as err:
            failed.append(Outcome(src, Path(src).stem, False, str(err), True))
    return jobs, failed


def outputs_of(job: Job, fmt: str, xml: bool = False) -> list[str]:
    """The file names a config job writes (a .blend's jewels are known only once it is open)."""
    model = [f"{job.name}.glb"] if fmt == "glb" else [f"{job.name}.gltf", f"{job.name}.bin"]
    return [
        f"{job.name}.passgraph.json",
        f"{job.name}.report.json",
        *([f"{job.name}.passgraph.xml"] if xml else []),
        *model,
    ]


def up_to_date(job: Job, out_dir, fmt: str, xml: bool = False) -> list[str] | None:
    """``resume``: the job's output paths if every one of them is newer than its input (and
    than this package's exporter), else None."""
    if job.kind != "config":
        return None
    try:
        newest_input = max(Path(job.source).stat().st_mtime, Path(__file__).stat().st_mtime)
        paths = [Path(out_dir) / n for n in outputs_of(job, fmt, xml)]
        if all(p.stat().st_mtime >= newest_input for p in paths):
            return [str(p) for p in paths]
    except OSError:
        pass
    return None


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
            cfg = config.load(job.source) if job.data is None else config.parse(job.data, job.source)
            root = scene.create_jewel(cfg, source_file=job.source)
            roots = [(root, cfg.options.get("variants") if job.data is None else job.variants)]
        else:
            bpy.ops.wm.open_mainfile(filepath=job.source, load_ui=False)
            scene.clear_caches()
            roots = [
                (o, None)
                for o in sorted(bpy.data.objects, key=lambda o: o.name)
                if o.jewel.is_jewel and o.parent is None
            ]
            if job.collection or not roots:
                return [_export_own(job, out_dir, fmt, t0, xml)]
    except JewelError as err:
        return [
            Outcome(
                job.source, job.name or Path(job.source).stem, False, str(err), True, seconds=time.perf_counter() - t0
            )
        ]
    except Exception as err:  # noqa: BLE001 - reported, the batch goes on
        return [
            Outcome(
                job.source, job.name or Path(job.source).stem, False, _unexpected(err), seconds=time.perf_counter() - t0
            )
        ]
    outcomes = []
    for root, variants in roots:
        t1 = time.perf_counter()
        name = root.name
        try:
            result = gltf.export_jewel(root, out_dir, fmt, variants=variants, xml=xml)
            outcomes.append(
                Outcome(
                    job.source,
                    result.name,
                    True,
                    paths=[str(p) for p in result.paths],
                    seconds=time.perf_counter() - (t0 if len(roots) == 1 else t1),
                    log=result.log,
                    products=job.products,
                )
            )
        except JewelError as err:
            outcomes.append(Outcome(job.source, name, False, str(err), True, seconds=time.perf_counter() - t1))
        except Exception as err:  # noqa: BLE001
            outcomes.append(Outcome(job.source, name, False, _unexpected(err), seconds=time.perf_counter() - t1))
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
                raise JewelError(
                    "--collection",
                    job.collection,
                    f"a collection of {Path(job.source).name} (it has "
                    f"{sorted(c.name for c in bpy.data.collections) or 'none'})",
                )
            objects, name = list(coll.all_objects), job.collection
        else:
            objects = [o for o in bpy.data.objects if o.type in {"MESH", "EMPTY"}]
            name = stem
            if not any(o.type == "MESH" for o in objects):
                raise JewelError("input", job.source, "a .blend holding jewels or mesh objects")
        name = "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "model"
        result = selection.export_selection(objects, out_dir, name, fmt, xml=xml)
        return Outcome(
            job.source,
            result.name,
            True,
            paths=[str(p) for p in result.paths],
            seconds=time.perf_counter() - t0,
            log=result.log,
        )
    except JewelError as err:
        return Outcome(job.source, job.collection or stem, False, str(err), True, seconds=time.perf_counter() - t0)
    except Exception as err:  # noqa: BLE001
        return Outcome(job.source, job.collection or stem, False, _unexpected(err), seconds=time.perf_counter() - t0)


def _unexpected(err: BaseException) -> str:
    tb = traceback.extract_tb(err.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(err).__name__}: {err}{where}"


def _warm() -> None:
    """Load ``bpy`` and what every first job would import or load (the exporter, scipy for the
    decomposition, the catalogues)."""
    _session()
    import scipy.sparse.csgraph  # noqa: F401
    import scipy.spatial  # noqa: F401

    from ..addon import compat, scene  # noqa: F401
    from ..domain import catalogue, report, weights  # noqa: F401
    from . import gltf, selection  # noqa: F401

    compat.import_gltf_exporter()
    catalogue.metals()
    catalogue.stones()


_WORKER: dict = {}
"""This worker process's Blender: ``seconds`` its start took, ``error`` why it failed, ``jobs``
how many jobs it ran."""
_BLENDER_THREAD = None


def on_blender_thread(fn, *args):
    """Run ``fn(*args)`` on this process's Blender thread and return its result: ``bpy`` is
    loaded and used by one and the same thread (a module loaded by one thread and driven by
    another crashes), which is not the thread Dask runs a task on."""
    return _blender_thread().submit(fn, *args).result()


def _blender_thread():
    """The Blender thread, started (loading ``bpy`` first thing) on first use."""
    global _BLENDER_THREAD
    from concurrent.futures import ThreadPoolExecutor

    if _BLENDER_THREAD is None:
        _BLENDER_THREAD = ThreadPoolExecutor(1, thread_name_prefix="blender")
        _BLENDER_THREAD.submit(_start_worker)
    return _BLENDER_THREAD


class BlenderWorker(WorkerPlugin):
    """Dask worker plugin: the worker process loads ``bpy`` once, when it joins the cluster
    (a replacement worker too), on a thread of its own that runs every job of the worker
    (:func:`on_blender_thread`). Blender and the exporter print on file descriptor 1: a
    worker's descriptor 1 is its stderr. numpy's BLAS/OpenMP get one thread (a worker runs one
    job at a time; the workers share the cores)."""

    name = "jewel-mirror-blender"
    idempotent = True

    def setup(self, worker=None):
        os.environ.update({k: "1" for k in _THREAD_VARIABLES})
        sys.stdout.flush()
        os.dup2(2, 1)
        _blender_thread()  # bpy loads now, while the client still plans


def _noop():
    return None


def _start_worker() -> None:
    t0 = time.perf_counter()
    try:
        _warm()
        _WORKER.update(error="", seconds=time.perf_counter() - t0)
    except BaseException as err:  # noqa: BLE001 - every job on this worker reports it
        _WORKER.update(error=f"{type(err).__name__}: {err}", seconds=time.perf_counter() - t0)
    _WORKER["pid"] = os.getpid()


def worker_state() -> dict:
    """Run on each worker (``Client.run``): its pid, Blender start seconds and error."""
    on_blender_thread(_noop)
    return dict(_WORKER)


def _unfit(where: str) -> str:
    return (
        f"the Dask worker {where} cannot load Blender's bpy ({_WORKER['error']}): start "
        "`dask worker` with the Python environment that has Jewel Mirror's requirements"
    )


def export_task(job: Job, out_dir: str, fmt: str, xml: bool, token: str = "") -> dict:
    """One job on a worker: ``{"outcomes", "files"}``. ``token``: a file the client keeps in
    ``out_dir`` during the batch ("": the folder is this worker's); a worker that does not see
    it does not see the folder and returns ``files``, ``[(name, bytes)]`` with the model last,
    for the client to write. A worker without ``bpy`` returns ``{"unfit": reason}``."""
    from distributed import get_worker

    on_blender_thread(_noop)
    if _WORKER["error"]:
        return {"unfit": _unfit(get_worker().address)}
    _WORKER["jobs"] = _WORKER.get("jobs", 0) + 1
    if not token or os.path.exists(token):
        return {"outcomes": on_blender_thread(run_job, job, out_dir, fmt, xml), "files": None}
    tmp = tempfile.mkdtemp(prefix="jewel_mirror-")
    try:
        outcomes = on_blender_thread(run_job, job, tmp, fmt, xml)
        files = [(Path(p).name, Path(p).read_bytes()) for o in outcomes for p in o.paths]
        return {"outcomes": outcomes, "files": files}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --- client side ----------------------------------------------------------------------------
CONNECT_TIMEOUT = 5.0
"""Seconds to reach a scheduler before ``--scheduler`` is refused."""
WORKER_TIMEOUT = 60.0
"""Seconds to wait for a scheduler's first worker."""


@dataclass
class Cluster:
    client: object
    description: str
    """``3 workers (embedded)`` or the scheduler's address."""
    dashboard: str
    """The Dask dashboard's address, or why there is none."""
    workers: dict
    """Worker address -> :func:`worker_state` (when the batch started)."""


DASHBOARD_TIMEOUT = 30.0
"""Seconds the dashboard's status page is waited for."""
DASHBOARD_404_S = 3.0
"""Seconds of "404 Not Found" after which a scheduler is taken to serve no dashboard."""


def _dashboard(client, remote: bool) -> str:
    """The dashboard's address once its status page answers, or why there is none (a
    scheduler's HTTP server answers 404 there when started with ``--no-dashboard`` or without
    bokeh)."""
    import urllib.error
    import urllib.request

    if not remote and not _has_bokeh():
        return "unavailable (Dask's dashboard needs bokeh: pip install bokeh)"
    link = client.dashboard_link
    start = time.monotonic()
    while True:  # its first page can take seconds on a busy machine (bokeh's imports)
        try:
            with urllib.request.urlopen(link, timeout=DASHBOARD_TIMEOUT):
                return link
        except urllib.error.HTTPError as err:
            if err.code == 404 and time.monotonic() - start > DASHBOARD_404_S:
                if client.run_on_scheduler(_has_bokeh):
                    return "unavailable (the scheduler serves none: it was started with --no-dashboard)"
                return "unavailable (the scheduler's Python has no bokeh, which Dask's dashboard needs)"
            last = err
        except OSError as err:
            last = err
        if time.monotonic() - start > DASHBOARD_TIMEOUT:
            return f"{link} (not answering from here: {last})"
        time.sleep(0.25)


@contextlib.contextmanager
def cluster(workers: int = 0, scheduler: str = ""):
    """A :class:`Cluster`: the scheduler at ``scheduler`` (``tcp://HOST:PORT``), or an embedded
    ``LocalCluster`` of ``workers`` processes (0: one per core), each warmed with ``bpy``;
    closed (the embedded one stopped) at the end. An unreachable scheduler, one without
    workers or a worker without ``bpy`` is a :class:`JewelError` naming the address."""
    from distributed import Client, LocalCluster

    local = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT}s", set_as_default=False)
            except (OSError, TimeoutError, ValueError) as err:
                raise JewelError(
                    "--scheduler",
                    scheduler,
                    "the address of a running Dask scheduler "
                    f"(tcp://HOST:PORT); none answered within {CONNECT_TIMEOUT:g} s "
                    f"({type(err).__name__})",
                ) from None
            try:
                client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
            except TimeoutError:
                client.close()
                raise JewelError(
                    "--scheduler",
                    scheduler,
                    "a scheduler with at least one worker "
                    f"(start one: dask worker {scheduler}); none joined within "
                    f"{WORKER_TIMEOUT:g} s",
                ) from None
            description = f"the scheduler at {scheduler}"
        else:
            n = workers if workers > 0 else (os.cpu_count() or 1)
            local = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address=":0" if _has_bokeh() else None,
                silence_logs=logging.CRITICAL,
                env={k: "1" for k in _THREAD_VARIABLES},
            )
            client = Client(local, set_as_default=False)
            description = f"{n} worker{'s' if n != 1 else ''} on this machine"
        try:
            client.register_plugin(BlenderWorker())
            states = client.run(worker_state)
            bad = {a: s for a, s in states.items() if s["error"]}
            if bad:
                address, state = next(iter(bad.items()))
                _WORKER.update(state)
                raise JewelError(
                    "--scheduler" if scheduler else "worker",
                    address,
                    "a worker that can load Blender's bpy; it cannot "
                    f"({state['error']}): start `dask worker` with the Python "
                    "environment that has Jewel Mirror's requirements",
                )
            yield Cluster(client, description, _dashboard(client, local is None), states)
        finally:
            client.close()
    finally:
        if local is not None:
            local.close()


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def _suspicious(dask_scheduler=None, keys=()):
    """Run on the scheduler: how often each task was on a worker that died."""
    return {k: dask_scheduler.tasks[k].suspicious for k in keys if k in dask_scheduler.tasks}


@contextlib.contextmanager
def _token(client, out_dir: Path):
    """A token file in ``out_dir`` for the batch (:func:`export_task`) and whether every
    worker sees it now."""
    token = out_dir / f".jewel_mirror-batch-{uuid.uuid4().hex}"
    token.write_text("")
    try:
        yield str(token), all(client.run(os.path.exists, str(token)).values())
    finally:
        token.unlink(missing_ok=True)


def export_all(
    sources,
    out_dir,
    fmt: str = "glb",
    workers: int = 0,
    progress=None,
    collection: str = "",
    xml: bool = False,
    scheduler: str = "",
    resume: bool = False,
    yes: bool = False,
    announce=None,
    on: Cluster | None = None,
) -> list[Outcome]:
    """Export every jewel of ``sources`` into ``out_dir`` on a Dask cluster; returns one
    outcome per jewel (input order; a sweep's files in the order of its combinations).
    ``workers``: the embedded cluster's worker processes (0: one per core, at most one per job);
    ``scheduler``: a running scheduler's address instead. ``progress(done, total, outcome)``
    is called as each jewel finishes, ``announce(line)`` with the cluster and its dashboard.
    ``collection``: for .blend inputs, the collection whose objects are exported as one model.
    ``xml``: also write each jewel's ``NAME.passgraph.xml``. ``resume``: a jewel whose outputs
    are newer than its input is skipped. More than :data:`~jewel_mirror.domain.sweep.MAX_PRODUCTS`
    products need ``yes``. ``on``: a :func:`cluster` already started (its workers warm), used
    instead of starting one."""
    from ..domain import sweep

    sources = [str(s) for s in sources]
    out_dir = Path(out_dir)
    planned, failed = plan(sources, collection)
    products = sum(j.products for j in planned)
    if products > sweep.MAX_PRODUCTS and not yes:
        raise JewelError(
            "sweep",
            products,
            f"at most {sweep.MAX_PRODUCTS} products in one batch " "without --yes (these inputs make that many)",
        )
    total = len(planned) + len(failed)
    done = 0
    order = {s: i for i, s in enumerate(sources)}
    results: dict[tuple[int, int], list[Outcome]] = {}

    def report(key, outs):
        nonlocal done
        results[key] = outs
        for o in outs:
            done += 1
            if progress:
                progress(done, total, o)

    for k, o in enumerate(failed):
        report((order[o.source], -1 - k), [o])
    todo = []
    for k, job in enumerate(planned):
        kept = up_to_date(job, out_dir, fmt, xml) if resume else None
        if kept is not None:
            report(
                (order[job.source], k),
                [Outcome(job.source, job.name, True, paths=kept, products=job.products, skipped=True)],
            )
        else:
            todo.append((k, job))
    if todo:
        n = max(1, min(workers if workers > 0 else (os.cpu_count() or 1), len(todo)))
        with contextlib.nullcontext(on) if on is not None else cluster(n, scheduler) as c:
            out_dir.mkdir(parents=True, exist_ok=True)
            if announce:
                announce(
                    f"exporting {len(todo)} jewel{'s' if len(todo) != 1 else ''} on "
                    f"{c.description}; Dask dashboard: {c.dashboard}"
                )
            embedded = on is None and not scheduler
            with contextlib.nullcontext(("", True)) if embedded else _token(c.client, out_dir) as (token, shared):
                if not shared and announce:
                    announce(
                        f"{out_dir} is not shared with every worker: those that do not see "
                        "it return their files and this command writes them"
                    )
                _run(c.client, todo, out_dir, fmt, xml, token, order, report)
    return [o for key in sorted(results) for o in results[key]]


def _run(client, todo, out_dir: Path, fmt, xml, token, order, report) -> None:
    from distributed import as_completed

    from ..domain.config import write_atomic

    futures = {}
    for k, job in todo:
        # the longest jobs first (higher priority), so that no worker is left with one long
        # jewel at the end; pure=False: every job runs, even one submitted twice
        # paths as the workers see them (a `dask worker` has a working folder of its own)
        sent = dataclasses.replace(job, source=str(Path(job.source).resolve()))
        fut = client.submit(
            export_task,
            sent,
            str(out_dir.resolve()),
            fmt,
            xml,
            token,
            key=f"export-{k}-{job.name}",
            priority=int(job.cost * 100),
            pure=False,
        )
        futures[fut] = (k, job)
    retried_keys: set[str] = set()
    for fut in as_completed(list(futures), loop=client.loop):
        k, job = futures[fut]
        key = (order[job.source], k)
        try:
            res = fut.result()
        except Exception as err:  # noqa: BLE001 - KilledWorker (lost too often) and the like
            report(key, [Outcome(job.source, job.name, False, _unexpected(err))])
            continue
        if "unfit" in res:
            report(key, [Outcome(job.source, job.name, False, res["unfit"])])
            continue
        outs = res["outcomes"]
        if res["files"] is not None:
            for name, data in res["files"]:  # in the worker's order: the model last
                write_atomic(out_dir / name, data)
        for o in outs:  # the inputs' and outputs' paths as given to this command
            o.source = job.source
            o.paths = [str(out_dir / Path(p).name) for p in o.paths]
        lost = client.run_on_scheduler(_suspicious, keys=[fut.key]).get(fut.key, 0)
        if lost:
            retried_keys.add(fut.key)
            for o in outs:
                o.retried = True
            for o in outs:  # what the lost worker left half-written (never in place of an output)
                for tmp in out_dir.glob(f".{o.name}.*.tmp"):
                    shutil.rmtree(tmp, ignore_errors=True)
        report(key, outs)
        fut.release()
