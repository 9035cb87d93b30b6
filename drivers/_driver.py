"""What every batch driver shares: PETSc options, argument agreement, ending the job on errors.

    from _driver import run_driver
    run_driver(main, build_parser())

- ``-gs_...`` PETSc/SLEPc options are taken out of the command line and put
  into the options database (the solvers read them with their prefixes);
- the parsed arguments must be equal on every rank
  (:func:`granslepc._mpi.check_agree`): a mismatch is an error on every rank,
  not a hang;
- an exception on any rank ends the whole job with its message: when every
  rank raised (granslepc's collective calls raise on all ranks together), rank
  0 prints the message once and all ranks exit with status 1; when only some
  ranks raised while others wait in a collective call, the failing ranks print
  it (prefixed by their rank) and ``MPI_Abort`` ends the job.
"""

from __future__ import annotations

import sys
import time

from mpi4py import MPI

from granslepc._mpi import check_agree
from granslepc.cli import insert_petsc_options, split_petsc_options

#: Seconds a failing rank waits for the others to fail too before aborting the job.
AGREE_SECONDS = 5.0


def _fail(errcomm, exc) -> None:
    message = f"{type(exc).__name__}: {exc}"
    if errcomm.size == 1:
        print(f"error: {message}", file=sys.stderr, flush=True)
        sys.exit(1)
    request = errcomm.Ibarrier()
    deadline = time.monotonic() + AGREE_SECONDS
    while not request.Test():
        if time.monotonic() > deadline:  # some rank is still working or waiting: abort
            print(f"error on rank {errcomm.rank}: {message}", file=sys.stderr, flush=True)
            errcomm.Abort(1)
        time.sleep(0.01)
    if errcomm.rank == 0:  # every rank failed: the same error, said once
        print(f"error: {message}", file=sys.stderr, flush=True)
    sys.exit(1)


def run_driver(main, parser, argv=None):
    """Parse ``argv`` (default sys.argv), check it agrees across ranks, run ``main(**args)``."""
    errcomm = MPI.COMM_WORLD.Dup()
    try:
        rest, petsc_options = split_petsc_options(list(sys.argv[1:] if argv is None else argv))
        args = vars(parser.parse_args(rest))
        check_agree(MPI.COMM_WORLD, parser.prog, petsc_options=petsc_options, **args)
        insert_petsc_options(petsc_options)
        return main(**args)
    except SystemExit:
        raise
    except BaseException as exc:  # noqa: BLE001 - any error must end every rank
        _fail(errcomm, exc)
