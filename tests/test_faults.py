"""Faults: a process killed in the middle of a write, a write error, an error on one MPI rank.

What must hold after each fault: nothing lost (a file that existed before is
intact), nothing corrupted (no file under a target name that does not read
back complete), no rank hung (every rank raises the same error and the
communicator stays usable; where a rank cannot be made to raise because it is
blocked inside a collective PETSc/SLEPc call, the failing rank ends the job
with its error). Processes that may crash or hang run as
subprocesses with timeouts; the MPI tests in this process arm a watchdog
(``faulthandler.dump_traceback_later``) that ends a hung rank with a traceback
instead of hanging the suite. No test measures time.
"""

from __future__ import annotations

import errno
import faulthandler
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import granslepc
from granslepc import Packing, PackingFileError
from granslepc.io.formats import read_packing, write_packing

TIMEOUT = 300  # s: a subprocess that takes longer is hung (or the machine is); the test fails
GRACE = 10  # s: once every rank is in the call (0.15 s of work), all must have raised by then
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}


@pytest.fixture(scope="module")
def old_and_new():
    """Two different packings: the file's content before a write, and what is being written."""
    return granslepc.data.packing("N14"), granslepc.data.packing("N400")


def leftovers(directory, name):
    """Temporary files of writes to ``directory / name`` that did not finish."""
    return sorted(p.name for p in directory.iterdir() if p.name.startswith(f".{name}.")
                  and p.name.endswith(".part"))


# ----------------------------------------------------------------------------- SIGKILL
# A child that writes ``new`` over the target and blocks at one point of the write
# (announcing it on stdout), so that the parent kills it exactly there.
KILL_CHILD = """
import os, sys, time
import h5py
import granslepc
from granslepc.io.formats import write_packing

point, target = sys.argv[1], sys.argv[2]

def block(*args, **kwargs):
    print("ready", flush=True)
    time.sleep(3600)

if point == "datasets":  # positions written, radii (and the rest) not yet
    create = h5py.Group.create_dataset
    def create_then_block(self, name, *args, **kwargs):
        if name == "radii":
            block()
        return create(self, name, *args, **kwargs)
    h5py.Group.create_dataset = create_then_block
elif point == "flush":  # every dataset written, the completion flag not yet
    h5py.File.flush = block
elif point == "fsync":  # the temporary file closed, not yet on disk for sure
    os.fsync = block
elif point == "replace":  # the temporary file complete, not yet renamed
    os.replace = block
write_packing(granslepc.data.packing("N400"), target)
print("finished", flush=True)
"""


def _kill_when_ready(cmd, **kwargs):
    """Start ``cmd``, wait for its "ready" line, SIGKILL it; returns its exit status."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)
    timer = threading.Timer(TIMEOUT, proc.kill)  # a child that never gets ready fails the test
    timer.start()
    try:
        line = proc.stdout.readline().strip()
    finally:
        timer.cancel()
    if line != "ready":
        proc.kill()
        _, err = proc.communicate(timeout=TIMEOUT)
        raise AssertionError(f"the writer did not reach its kill point: {line!r} {err}")
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=TIMEOUT)
    return proc.returncode


KILL_POINTS = [("target.h5", p) for p in ("datasets", "flush", "fsync", "replace")] + \
    [("target.xyz", p) for p in ("fsync", "replace")]


@pytest.mark.parametrize(("name", "point"), KILL_POINTS)
def test_sigkill_during_a_write_leaves_the_old_file(tmp_path, old_and_new, name, point):
    old, _ = old_and_new
    target = tmp_path / name
    write_packing(old, target)
    status = _kill_when_ready([sys.executable, "-c", KILL_CHILD, point, str(target)])
    assert status == -signal.SIGKILL
    assert read_packing(target) == old  # nothing lost, nothing corrupted
    parts = leftovers(tmp_path, name)  # the killed write's temporary file
    assert len(parts) == 1
    if point in ("datasets", "flush"):  # before the completion flag: never reads as complete
        # empty (the image is still in memory) or unsealed: refused before HDF5 reads it
        with pytest.raises(PackingFileError, match="empty|damaged|incomplete|lacks|not a readable"):
            read_packing(tmp_path / parts[0], format="hdf5")
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == [name]


def test_sigkill_at_random_moments_of_repeated_writes(tmp_path, old_and_new):
    # A child overwrites the target with the two packings in turn, as fast as it can; it is
    # killed at a random moment, five times. The target must always read as one of them.
    old, new = old_and_new
    target = tmp_path / "target.h5"
    old.save(target)
    code = textwrap.dedent("""
        import sys
        import granslepc
        packings = [granslepc.data.packing("N400"), granslepc.data.packing("N14")]
        print("ready", flush=True)
        i = 0
        while True:
            packings[i % 2].save(sys.argv[1])
            i += 1
    """)
    rng = random.Random(2026)
    for _ in range(5):
        proc = subprocess.Popen([sys.executable, "-c", code, str(target)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        threading.Event().wait(rng.uniform(0.0, 0.5))  # a random moment, not a measurement
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=TIMEOUT)
        assert read_packing(target) in (old, new)
        for part in leftovers(tmp_path, target.name):
            os.unlink(tmp_path / part)


# ----------------------------------------------------------------------------- write errors
# A child whose files may not grow beyond 8 KiB (RLIMIT_FSIZE; SIGXFSZ ignored, so the
# write fails with EFBIG like a full disk fails with ENOSPC): a real write error, inside
# HDF5's C code or Python's, for any user.
LIMIT_CHILD = """
import os, resource, signal, sys
import granslepc
from granslepc.io.formats import write_packing

target = sys.argv[1]
big = granslepc.data.packing("N400")
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))
try:
    write_packing(big, target)
except Exception as exc:
    del exc
    print("raised", flush=True)
else:
    print("no error", flush=True)
"""


def _write_over_limit(tmp_path, name, old):
    target = tmp_path / name
    write_packing(old, target)
    before = target.read_bytes()
    res = subprocess.run([sys.executable, "-c", LIMIT_CHILD, str(target)], capture_output=True,
                         text=True, timeout=TIMEOUT)
    return target, before, res


@pytest.mark.parametrize("name", ["target.xyz", "target.vtp"])
def test_write_error_in_a_text_writer(tmp_path, old_and_new, name):
    old, _ = old_and_new
    target, before, res = _write_over_limit(tmp_path, name, old)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "raised"
    assert target.read_bytes() == before  # the old file, byte for byte
    assert leftovers(tmp_path, name) == []
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_write_error_inside_hdf5(tmp_path, old_and_new):
    # the HDF5 image is built in memory and written by plain file writes: the limit is an
    # OSError of that write (it once ended the process inside h5py's clean-up)
    old, _ = old_and_new
    target, before, res = _write_over_limit(tmp_path, "target.h5", old)
    assert res.returncode == 0, f"exit status {res.returncode}: {res.stderr[-2000:]}"
    assert res.stdout.strip() == "raised"
    assert target.read_bytes() == before
    assert leftovers(tmp_path, "target.h5") == []


@pytest.mark.parametrize("where", ["dataset", "fsync"])
def test_disk_full_during_a_packing_write(tmp_path, old_and_new, monkeypatch, where):
    # ENOSPC raised where the HDF5 writer writes a dataset, or when the file is synced
    old, new = old_and_new
    target = tmp_path / "target.h5"
    old.save(target)
    full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    if where == "dataset":
        create = h5py.Group.create_dataset

        def create_or_fail(self, name, *args, **kwargs):
            if name == "radii":
                raise full
            return create(self, name, *args, **kwargs)

        monkeypatch.setattr(h5py.Group, "create_dataset", create_or_fail)
    else:
        def fsync_fails(fd):
            raise full

        monkeypatch.setattr(os, "fsync", fsync_fails)
    with pytest.raises(OSError, match="No space left on device") as info:
        new.save(target)
    assert info.value.errno == errno.ENOSPC
    monkeypatch.undo()
    assert Packing.load(target) == old
    assert leftovers(tmp_path, "target.h5") == []
    assert [p.name for p in tmp_path.iterdir()] == ["target.h5"]


def test_cli_output_to_a_full_device(tmp_path):
    # /dev/full: every write fails with ENOSPC, a real full disk for the summary printed
    if not os.path.exists("/dev/full"):
        pytest.fail("/dev/full is missing (Linux provides it)")
    script = Path(sys.executable).parent / "granslepc"
    with open("/dev/full", "w") as full:
        res = subprocess.run([str(script), "info", str(granslepc.data.packing_path("N14"))],
                             stdout=full, stderr=subprocess.PIPE, text=True, timeout=TIMEOUT)
    assert res.returncode == 2
    assert "No space left on device" in res.stderr and "Traceback" not in res.stderr


# ----------------------------------------------------------------------------- MPI
@pytest.fixture
def watchdog():
    """End this rank with a traceback if the test hangs (instead of hanging the suite)."""
    faulthandler.dump_traceback_later(TIMEOUT, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def _still_usable(comm):
    assert comm.allreduce(1) == comm.size


def _shared_dir(comm, tmp_path):
    return Path(comm.bcast(str(tmp_path), root=0))


@pytest.mark.mpi
def test_rank0_read_error_is_raised_on_every_rank(comm, tmp_path, watchdog):
    d = _shared_dir(comm, tmp_path)
    bad = d / "damaged.h5"
    if comm.rank == 0:
        bad.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    comm.Barrier()
    with pytest.raises(PackingFileError, match="damaged.h5"):
        Packing.load(bad, comm=comm)
    _still_usable(comm)


@pytest.mark.mpi
def test_rank0_disk_full_during_a_collective_write(comm, tmp_path, old_and_new, monkeypatch,
                                                   watchdog):
    old, new = old_and_new
    d = _shared_dir(comm, tmp_path)
    target = d / "target.h5"
    write_packing(old, target, comm=comm)
    comm.Barrier()
    if comm.rank == 0:
        def fsync_fails(fd):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        monkeypatch.setattr(os, "fsync", fsync_fails)
    with pytest.raises(OSError, match="No space left on device"):
        write_packing(new, target, comm=comm)
    monkeypatch.undo()
    assert Packing.load(target, comm=comm) == old
    if comm.rank == 0:
        assert leftovers(d, "target.h5") == []
    _still_usable(comm)


@pytest.mark.mpi
def test_one_rank_fails_while_assembling_the_model(comm, watchdog, monkeypatch):
    import granslepc.model
    from granslepc.model import LinearModel

    packing = granslepc.data.packing("N14")
    if comm.rank == comm.size - 1:
        def out_of_memory(*args, **kwargs):
            raise MemoryError(f"rank {comm.rank}: cannot allocate its rows")
        monkeypatch.setattr(granslepc.model, "assemble_rows", out_of_memory)
    with pytest.raises(MemoryError, match=f"rank {comm.size - 1}"):
        LinearModel.from_packing(packing, comm=comm)
    monkeypatch.undo()
    model = LinearModel.from_packing(packing, comm=comm)  # the next collective call works
    assert model.n_grains == 14
    _still_usable(comm)


@pytest.mark.mpi
def test_rank0_fails_in_the_dense_solve(comm, watchdog, monkeypatch):
    import granslepc.modes.dense as dense
    from granslepc.model import LinearModel
    from granslepc.modes import solve_modes

    model = LinearModel.from_packing(granslepc.data.packing("N14"), comm=comm)
    if comm.rank == 0:
        def fails(*args, **kwargs):
            raise np.linalg.LinAlgError("LAPACK failed on rank 0")
        monkeypatch.setattr(dense, "_dense_rank0", fails)
    with pytest.raises(np.linalg.LinAlgError, match="rank 0"):
        solve_modes(model, method="dense")
    monkeypatch.undo()
    assert len(solve_modes(model, method="dense")) == model.n_dof
    _still_usable(comm)


# An error injected on the last rank while rank 0 is inside a collective SLEPc/MUMPS call:
# the PEP solve, the refinement's factorizations, the continuation's factorization
# (trace_modes with the matrices on both ranks) or the effective mass's per-frequency solve.
# Rank 0 is blocked in C and cannot be made to raise: the failing rank must end the job with
# its error (MPI_Abort) once the grace has passed, instead of leaving rank 0 waiting for
# ever. Run as an mpiexec subprocess, since the job is meant to end.
HANG_CHILD = """
import sys
import numpy as np
from mpi4py import MPI
import granslepc
import granslepc.continuation.operators as operators
import granslepc.effective_mass as effective_mass
import granslepc.modes.finalize as finalize
import granslepc.modes.pep as pep
from granslepc.model import Damping, LinearModel
from granslepc.modes import solve_modes

comm = MPI.COMM_WORLD
model = LinearModel.from_packing(granslepc.data.packing("N14"),
                                 damping=Damping("contact", 2e-7), comm=comm)
where = sys.argv[1]
patched = {"pep": (pep.PEPSolver, "solve"), "refine": (finalize, "refine_pairs"),
           "trace_modes": (operators.SparseFamily, "factor"),
           "effective_mass": (effective_mass._FrequencySolver, "solve")}[where]
def call():
    if where == "trace_modes":
        granslepc.trace_modes(model, np.linspace(0, 1e-6, 5), start=[3.4e4], method="mumps")
    elif where == "effective_mass":
        granslepc.effective_mass(model, np.linspace(1e3, 1e5, 8))
    else:
        solve_modes(model, nev=4, target=3e4, method="pep")
def injected(*args, **kwargs):
    raise MemoryError(f"injected on rank {comm.rank}")
if comm.rank == comm.size - 1:
    setattr(*patched, injected)
print(f"solving {comm.rank}", flush=True)
try:
    call()
except MemoryError as exc:
    print(f"raised {comm.rank}: {exc}", flush=True)
else:
    print(f"no error {comm.rank}", flush=True)
"""
ERROR_GRACE = 2  # s: the library's grace for the others (GRANSLEPC_ERROR_GRACE) in the child


@pytest.mark.parametrize("where, what", [
    ("pep", "solve_modes"), ("refine", "solve_modes"), ("trace_modes", "trace_modes"),
    ("effective_mass", "effective_mass")])
def test_error_on_one_rank_inside_a_solve_ends_the_job(where, what):
    env = dict(os.environ, **MPI_ENV, GRANSLEPC_ERROR_GRACE=str(ERROR_GRACE))
    proc = subprocess.Popen([shutil.which("mpiexec"), "-n", "2", sys.executable, "-c",
                             HANG_CHILD, where], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    said, errors = [], []  # the ranks' lines may arrive interleaved: count words, not lines
    threading.Thread(target=lambda: said.extend(iter(lambda: proc.stdout.read(1), "")),
                     daemon=True).start()
    threading.Thread(target=lambda: errors.extend(proc.stderr), daemon=True).start()
    try:
        # both ranks have started the solve (imports, model: not timed) ...
        deadline = time.monotonic() + TIMEOUT
        while "".join(said).count("solving") < 2 and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "".join(said).count("solving") == 2, "".join(said)
        # ... then the job must end, within the library's grace and GRACE for MPI_Abort
        code = proc.wait(timeout=ERROR_GRACE + GRACE)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # mpiexec and its ranks (our own session)
            proc.wait(timeout=TIMEOUT)
    assert code != 0
    out, text = "".join(said), "".join(errors)
    assert "no error" not in out and "raised" not in out, out  # nobody went on, or raised
    assert f"{what} raised on rank 1 of 2" in text, text[-2000:]
    assert "MemoryError: injected on rank 1" in text, text[-2000:]
