# SPDX-License-Identifier: GPL-3.0-or-later
"""Batch export on Dask: sweeps and their listing, a real scheduler with two real workers
beside the embedded cluster (the same bytes), a worker killed mid-batch, a worker without
bpy, bad input, --resume."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _sweep_file(tmp_path: Path, example: str, sweep: list, name: str = "") -> Path:
    data = json.loads((EXAMPLES / f"{example}.json").read_text())
    data.pop("$schema", None)
    data["sweep"] = sweep
    path = tmp_path / f"{name or example}.json"
    path.write_text(json.dumps(data))
    return path


SIGNET_SWEEP = [
    {"axis": "metal", "values": ["gold_14k_yellow", "silver_925"]},
    {"axis": "ring_size", "part": "band", "values": [7, 9.5]},
]
"""4 products in 2 files (a metal-only ring: quick to export)."""


def _run(*args, timeout=300, env=None, cwd=ROOT, **kwargs):
    return subprocess.run(
        [sys.executable, "-m", "jewel_mirror", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env=env,
        **kwargs,
    )


# --- sweep --list (nothing built) ----------------------------------------------------------
def test_sweep_list_names_every_product_its_file_and_variant(tmp_path):
    # the command builds nothing: a bpy that cannot be imported ahead of the real one on its path
    (tmp_path / "bpy.py").write_text("raise ImportError('sweep --list started Blender')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])))
    proc = _run("sweep", EXAMPLES / "sweeps" / "solitaire_collection.json", "--list", timeout=60, env=env)
    assert proc.returncode == 0, proc.stderr
    rows = [line.split("\t") for line in proc.stdout.splitlines()]
    assert len(rows) == 3 * 3 * 2 * 4 == len({r[0] for r in rows})
    assert "72 products in 8 files" in proc.stderr
    assert ["solitaire_ring--gold_18k_rose--ruby--1ct--us7", "solitaire_ring--1ct--us7", "gold_18k_rose--ruby"] in rows
    assert len({r[1] for r in rows}) == 8  # metal and gem are variants of one file
    # a jewel without a sweep is one product, itself
    proc = _run("sweep", EXAMPLES / "signet_ring.json", timeout=60)
    assert proc.stdout == "signet_ring\tsignet_ring\t-\n" and "1 product in 1 file" in proc.stderr


def test_the_sweep_example_is_valid_by_the_schema_and_the_schema_refuses_a_bad_axis():
    import jsonschema

    from jewel_mirror.domain import config

    schema = json.loads((ROOT / "schemas" / "jewel.schema.json").read_text())
    path = EXAMPLES / "sweeps" / "solitaire_collection.json"
    data = json.loads(path.read_text())
    jsonschema.validate(data, schema)
    assert config.to_dict(config.load(path))["sweep"] == data["sweep"]  # kept on a round trip
    data["sweep"][1]["values"].append("kryptonite")
    with pytest.raises(jsonschema.ValidationError, match="kryptonite"):
        jsonschema.validate(data, schema)
    del data["sweep"][1]["part"]  # a gem axis names its part
    data["sweep"][1]["values"].pop()
    with pytest.raises(jsonschema.ValidationError, match="part"):
        jsonschema.validate(data, schema)


def test_product_names_carry_each_value_with_its_unit_and_stay_within_blenders_limit():
    from jewel_mirror.domain import config, sweep
    from jewel_mirror.domain.errors import JewelError

    data = json.loads((EXAMPLES / "pave_band.json").read_text())
    data["sweep"] = [
        {"axis": "ring_size", "part": "band", "values": ["M", "N"]},
        {"axis": "size", "part": "pave", "values": [1.1, 1.25]},
        {"axis": "ring_size", "part": "band", "system": "us", "values": [6.5]},
    ]
    with pytest.raises(JewelError, match=r"sweep\[2\]\.axis.*sweep\[0\] sweeps the same part"):
        sweep.files(config.parse(data), data)
    data["sweep"].pop()
    names = [p.name for f in sweep.files(config.parse(data), data) for p in f.products]
    assert names == [
        "pave_band--ukm--1_1mm",
        "pave_band--ukm--1_25mm",
        "pave_band--ukn--1_1mm",
        "pave_band--ukn--1_25mm",
    ]
    data["name"] = "a_very_long_pave_band_name_of_forty_eight_chars_"[:48]
    data["sweep"].append({"axis": "gem", "part": "pave", "values": ["diamond", "cubic_zirconia"]})
    with pytest.raises(JewelError, match="at most 63 characters"):
        sweep.files(config.parse(data), data)


@pytest.mark.parametrize(
    "example, axis, field, expected",
    [
        (
            "signet_ring",
            {"axis": "metal", "values": ["gold_18k_purple"]},
            "sweep[0].values[0]",
            "got 'gold_18k_purple', expected one of: gold_14k_rose",
        ),
        (
            "solitaire_ring",
            {"axis": "gem", "part": "centre", "values": ["diamond", "kryptonite"]},
            "sweep[0].values[1]",
            "got 'kryptonite', expected one of: amethyst",
        ),
        ("signet_ring", {"axis": "gem", "part": "band", "values": ["ruby"]}, "sweep[0].part", "a part with a stone"),
        (
            "signet_ring",
            {"axis": "gem", "part": "centre", "values": ["ruby"]},
            "sweep[0].part",
            "a part of signet_ring: band, face",
        ),
        (
            "signet_ring",
            {"axis": "ring_size", "part": "band", "values": []},
            "sweep[0].values",
            "got [], expected a non-empty list",
        ),
        (
            "signet_ring",
            {"axis": "ring_size", "part": "band", "values": [99]},
            "sweep[0].values[0]",
            "expected a us ring size in",
        ),
        ("signet_ring", {"axis": "colour", "values": ["red"]}, "sweep[0].axis", "one of metal, gem"),
    ],
)
def test_bad_sweep_axis_one_message_exit_2_nothing_written(tmp_path, example, axis, field, expected):
    path = _sweep_file(tmp_path, example, [axis])
    out = tmp_path / "out"
    for command in (("sweep", path, "--list"), ("validate", path), ("export", path, "--out", out)):
        proc = _run(*command, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert field in proc.stderr and expected in proc.stderr and str(path) in proc.stderr
        assert "Traceback" not in proc.stderr
    assert not out.exists() or not list(out.iterdir())


def test_more_products_than_the_maximum_need_yes(tmp_path):
    # 15 metals x 14 gems x 6 sizes = 1260 products > 1000, in 6 files
    from jewel_mirror.domain import catalogue

    path = _sweep_file(
        tmp_path,
        "solitaire_ring",
        [
            {"axis": "metal", "values": sorted(catalogue.metals())},
            {"axis": "gem", "part": "centre", "values": sorted(catalogue.stones())},
            {"axis": "size", "part": "centre", "values": [0.25, 0.5, 0.75, 1.0, 1.5, 2.0]},
        ],
    )
    out = tmp_path / "out"
    proc = _run("export", path, "--out", out, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "sweep: got 1260, expected at most 1000 products" in proc.stderr and "--yes" in proc.stderr
    assert not out.exists()


def test_unreachable_scheduler_is_one_message_naming_the_address(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = _run("export", EXAMPLES / "signet_ring.json", "--out", out, "--scheduler", address, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert f"--scheduler: got '{address}'" in proc.stderr and "Traceback" not in proc.stderr
    assert time.monotonic() - t0 < 60
    assert not out.exists() or not list(out.iterdir())


# --- a real scheduler and real workers -------------------------------------------------------
class DaskProcesses:
    """A ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1 (random ports), each in
    a process group of its own, ended at the end with everything they started."""

    def __init__(self, tmp: Path, dashboard: bool = True):
        self.tmp, self.procs = tmp / "dask", []  # a working folder of their own
        self.tmp.mkdir()
        tmp = self.tmp
        file = tmp / "scheduler.json"
        self._start(
            "scheduler",
            *("--host", "127.0.0.1", "--port", "0"),
            *(("--dashboard-address", "127.0.0.1:0") if dashboard else ("--no-dashboard",)),
            *("--scheduler-file", file),
        )
        deadline = time.monotonic() + 60
        while not file.exists() or not file.read_text().strip():
            assert time.monotonic() < deadline, "the scheduler did not start"
            assert self.procs[0].poll() is None, "the scheduler exited"
            time.sleep(0.1)
        self.address = json.loads(file.read_text())["address"]

    def _start(self, *args, env=None, prefix=()):
        log = open(self.tmp / f"dask-{len(self.procs)}.log", "w")  # noqa: SIM115 - kept open
        self.procs.append(
            subprocess.Popen(
                [*map(str, prefix), sys.executable, "-m", "dask", *map(str, args)],
                stdout=log,
                stderr=log,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                env=env,
                cwd=self.tmp,
            )
        )

    def worker(self, env=None, hiding: Path | None = None):
        """A worker; ``hiding``: a folder the worker does not see (an empty one of its own
        mounted over it: a machine without the client's folder)."""
        prefix = (
            () if hiding is None else ("unshare", "-m", "sh", "-c", 'mount -t tmpfs none "$0" && exec "$@"', hiding)
        )
        self._start(
            "worker", self.address, "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1", env=env, prefix=prefix
        )

    def worker_pids(self, n: int) -> dict:
        """{address: pid} of the worker processes (not their nannies), once ``n`` joined."""
        from distributed import Client

        with Client(self.address, timeout="20s", set_as_default=False) as client:
            client.wait_for_workers(n, timeout=120)
            return client.run(os.getpid)

    def close(self):
        for p in reversed(self.procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                pass
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)  # and whatever it left in its group
            p.wait(timeout=20)


@pytest.fixture
def dask_processes(tmp_path):
    procs = DaskProcesses(tmp_path)
    yield procs
    procs.close()
    deadline = time.monotonic() + 30
    for p in procs.procs:  # no process left behind, children (the workers) included
        while True:
            try:
                os.killpg(p.pid, 0)
            except ProcessLookupError:
                break
            assert time.monotonic() < deadline, f"processes of {p.args[3]} left running"
            time.sleep(0.2)


def _outputs(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.suffix == ".json"}


def _check_whole(out: Path, names) -> None:
    """Every jewel's three outputs are there and whole: the glb's own length and JSON chunk,
    the pass graph and report parse."""
    import struct

    for name in names:
        glb = (out / f"{name}.glb").read_bytes()
        magic, _, length = struct.unpack_from("<4sII", glb)
        assert magic == b"glTF" and length == len(glb), name
        chunk_len, chunk_type = struct.unpack_from("<I4s", glb, 12)
        assert chunk_type == b"JSON"
        json.loads(glb[20 : 20 + chunk_len])
        assert json.loads((out / f"{name}.passgraph.json").read_text())["passes"]
        json.loads((out / f"{name}.report.json").read_text())
    assert not list(out.glob(".*")), "a half-written temporary left in the output folder"


def _assert_dashboard_answers(text: str):
    """The dashboard address printed in ``text`` serves Dask's status page."""
    import re
    import urllib.request

    found = re.search(r"Dask dashboard: (http://\S+)", text)
    assert found, f"no dashboard address printed: {text[-500:]}"
    with urllib.request.urlopen(found[1], timeout=60) as reply:
        assert reply.status == 200
        assert b"Dask" in reply.read()


@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_the_embedded_clusters_dashboard_answers_while_the_batch_runs():
    # in a child process, as the command runs it (its workers spawned from a plain interpreter)
    code = (
        "import sys\n"
        "sys.path.insert(0, {tests!r})\n"
        "from test_batch import _assert_dashboard_answers\n"
        "from jewel_mirror.export import batch\n"
        "with batch.cluster(workers=1) as c:\n"
        "    assert c.description == '1 worker on this machine', c.description\n"
        "    _assert_dashboard_answers(f'Dask dashboard: {{c.dashboard}}')\n"
        "print('answered')\n"
    ).format(tests=str(ROOT / "tests"))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0 and "answered" in proc.stdout, proc.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_a_scheduler_without_dashboard_is_said_so_not_given_a_dead_address(tmp_path):
    from jewel_mirror.export import batch

    procs = DaskProcesses(tmp_path, dashboard=False)
    try:
        procs.worker()
        with batch.cluster(scheduler=procs.address) as c:
            assert c.dashboard == "unavailable (the scheduler serves none: it was started with --no-dashboard)"
    finally:
        procs.close()


@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_sweep_on_a_scheduler_with_two_workers_equals_the_embedded_cluster(tmp_path, dask_processes):
    path = _sweep_file(tmp_path, "signet_ring", SIGNET_SWEEP)
    dask_processes.worker()
    dask_processes.worker()
    pids = dask_processes.worker_pids(2)
    remote, local = tmp_path / "remote", tmp_path / "local"
    # paths relative to the command's folder, not the workers'
    proc = _run("export", path.name, "--out", "remote", "--scheduler", dask_processes.address, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"on the scheduler at {dask_processes.address}" in proc.stderr
    _assert_dashboard_answers(proc.stderr)  # the scheduler's own, still running
    files = ["signet_ring--us7", "signet_ring--us9_5"]
    assert sorted(line.split("\t")[0] for line in proc.stdout.splitlines()) == files
    assert all(line.split("\t")[1].startswith("remote/") for line in proc.stdout.splitlines())
    assert "exported 2 of 2 jewels" in proc.stderr and "(4 products)" in proc.stderr
    _check_whole(remote, files)
    # the products that differ in metal only are variants of one file
    glb = (remote / "signet_ring--us7.glb").read_bytes()
    doc = json.loads(glb[20 : 20 + int.from_bytes(glb[12:16], "little")])
    names = [v["name"] for v in doc["extensions"]["KHR_materials_variants"]["variants"]]
    assert names == ["default", "gold_14k_yellow", "silver_925"]
    proc = _run("export", path, "--out", local, "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    assert "on 2 workers on this machine" in proc.stderr
    assert "Dask dashboard: http://127.0.0.1:" in proc.stderr
    assert _outputs(remote) == _outputs(local)  # pass graphs and reports, byte for byte
    assert dask_processes.worker_pids(2) == pids  # the same warm workers, none restarted


@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_an_embedded_worker_killed_mid_batch_is_replaced_and_its_job_retried(tmp_path):
    import psutil

    path = _sweep_file(tmp_path, "solitaire_ring", [{"axis": "ring_size", "part": "band", "values": [5, 6, 7, 8]}])
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "jewel_mirror", "export", path, "--out", out, "--workers", "2"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    err_lines = []
    for line in proc.stderr:
        err_lines.append(line)
        if line.startswith("[1/4] ok"):  # a worker of the command's own cluster, mid-job
            workers = [
                p for p in psutil.Process(proc.pid).children(recursive=True) if "spawn_main" in " ".join(p.cmdline())
            ]
            assert len(workers) == 2
            workers[0].kill()
            break
    stdout, rest = proc.communicate(timeout=300)
    stderr = "".join(err_lines) + rest
    assert proc.returncode == 0, stderr
    summary = next(line for line in stderr.splitlines() if line.startswith("exported"))
    assert summary.startswith("exported 4 of 4 jewels") and "retried after their worker was lost" in summary
    _check_whole(out, [f"solitaire_ring--us{n}" for n in range(5, 9)])


@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_a_worker_without_the_output_folder_returns_its_files_to_the_command(tmp_path, dask_processes):
    hidden = tmp_path / "hidden"
    hidden.mkdir()
    probe = subprocess.run(["unshare", "-m", "sh", "-c", 'mount -t tmpfs none "$0"', hidden], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("no mount namespaces here (unshare -m): cannot hide a folder from a worker")
    path = _sweep_file(tmp_path, "signet_ring", SIGNET_SWEEP)
    dask_processes.worker(hiding=hidden)
    dask_processes.worker_pids(1)
    out = hidden / "out"
    proc = _run("export", path, "--out", out, "--scheduler", dask_processes.address, "--xml")
    assert proc.returncode == 0, proc.stderr
    assert f"{out} is not shared with every worker" in proc.stderr
    files = ["signet_ring--us7", "signet_ring--us9_5"]
    _check_whole(out, files)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"{n}{s}" for n in files for s in (".glb", ".passgraph.json", ".passgraph.xml", ".report.json")
    )
    for line in proc.stdout.splitlines():  # the paths printed are the command's own
        assert all(Path(p).parent == out for p in line.split("\t")[1:])


@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_a_worker_killed_mid_batch_its_jobs_are_retried_and_every_output_is_whole(tmp_path, dask_processes):
    path = _sweep_file(
        tmp_path, "solitaire_ring", [{"axis": "ring_size", "part": "band", "values": [5, 6, 7, 8, 9, 10]}]
    )
    dask_processes.worker()
    dask_processes.worker()
    pids = dask_processes.worker_pids(2)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "jewel_mirror", "export", path, "--out", out, "--scheduler", dask_processes.address],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    err_lines = []
    for line in proc.stderr:
        err_lines.append(line)
        if line.startswith("[1/6] ok"):  # both workers busy with the next jobs: kill one
            os.kill(next(iter(pids.values())), signal.SIGKILL)
            break
    stdout, rest = proc.communicate(timeout=300)
    stderr = "".join(err_lines) + rest
    assert proc.returncode == 0, stderr
    files = [f"solitaire_ring--us{n}" for n in range(5, 11)]
    assert sorted(line.split("\t")[0] for line in stdout.splitlines()) == sorted(files)
    summary = next(line for line in stderr.splitlines() if line.startswith("exported"))
    assert summary.startswith("exported 6 of 6 jewels") and "retried after their worker was lost" in summary
    retried = summary.split("lost: ")[1].split(", ")
    assert retried and set(retried) <= set(files)
    assert sum("[retried: its worker was lost]" in line for line in stderr.splitlines()) == len(retried)
    _check_whole(out, files)
    assert len(dask_processes.worker_pids(2)) == 2  # the nanny started a replacement


@pytest.mark.slow
def test_a_worker_that_cannot_import_bpy_is_a_clear_error_not_a_hang(tmp_path, dask_processes):
    broken = tmp_path / "no_bpy"
    broken.mkdir()
    (broken / "bpy.py").write_text('raise ImportError("no Blender in this Python")\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(broken), os.environ.get("PYTHONPATH", "")]))
    dask_processes.worker(env=env)
    dask_processes.worker_pids(1)
    out = tmp_path / "out"
    t0 = time.monotonic()
    proc = _run(
        "export", EXAMPLES / "signet_ring.json", "--out", out, "--scheduler", dask_processes.address, timeout=180
    )
    assert proc.returncode == 2, proc.stderr
    assert "cannot (ImportError: no Blender in this Python)" in proc.stderr
    assert "dask worker" in proc.stderr and "tcp://127.0.0.1:" in proc.stderr
    assert time.monotonic() - t0 < 120
    assert not out.exists() or not list(out.iterdir())


# --- resume ------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.blender  # in the worker processes
def test_resume_skips_what_is_up_to_date_and_redoes_a_changed_input(tmp_path):
    path = _sweep_file(tmp_path, "signet_ring", SIGNET_SWEEP)
    out = tmp_path / "out"
    assert _run("export", path, "--out", out, "--workers", "1").returncode == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    proc = _run("export", path, "--out", out, "--resume")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("skipped (up to date)") == 2 and "2 up to date, skipped" in proc.stderr
    assert "Dask" not in proc.stderr  # nothing to do: no cluster started
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    (out / "signet_ring--us9_5.report.json").unlink()  # one output missing: that jewel again
    proc = _run("export", path, "--out", out, "--resume", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "ok signet_ring--us9_5 (" in proc.stderr and "ok signet_ring--us7 skipped" in proc.stderr
    os.utime(path)  # the input changed: everything again
    proc = _run("export", path, "--out", out, "--resume", "--workers", "1")
    assert "skipped" not in proc.stderr and "exported 2 of 2" in proc.stderr
