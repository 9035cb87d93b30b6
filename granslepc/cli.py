"""The ``granslepc`` command line.

Subcommands::

    granslepc paper   [--packing FILE]            the main job (see README)
    granslepc info    FILE                        summary of a packing file
    granslepc pack    --grains N --seed S --out FILE
    granslepc convert IN OUT                      between packing formats
    granslepc petsc                               which PETSc/SLEPc is in use

Every error exits non-zero with a message naming the problem, and leaves no
half-written file behind.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

from . import __version__, data
from .errors import GranslepcError

__all__ = ["main", "default_packing_path", "DATA_DIR"]

DATA_DIR = data.DIRECTORY


def default_packing_path(n_mobile: int = 400) -> Path:
    """Path of a shipped packing (``granslepc/data/packing_N{n_mobile}.h5``)."""
    return data.packing_path(f"N{n_mobile}")


def _load(path):
    from .io.formats import read_packing
    return read_packing(path)


def _cmd_paper(args) -> int:
    path = Path(args.packing) if args.packing else default_packing_path(400)
    packing = _load(path)
    print(f"granslepc {__version__}: reproduction of Hu, Makse, Valenza & Johnson")
    print(f"packing: {path}")
    print(packing.summary())
    return 0


def _cmd_info(args) -> int:
    packing = _load(args.file)
    print(f"packing: {args.file}")
    print(packing.summary())
    return 0


def _cmd_pack(args) -> int:
    from .dem import generate_packing
    from .grains import Grains

    out = Path(args.out)
    if not out.parent.is_dir():
        raise GranslepcError(f"cannot write {out}: directory {out.parent} does not exist")
    if out.suffix not in (".h5", ".hdf5"):
        raise GranslepcError(f"--out must be an HDF5 file ending in .h5, got {out}")
    start = time.perf_counter()
    last = [0.0]

    def progress(stage, fraction, message=""):
        now = time.perf_counter()
        if now - last[0] >= args.progress_interval or fraction >= 1.0:
            last[0] = now
            print(f"[{now - start:7.1f} s] {stage:<10} {100 * fraction:5.1f}%  {message}",
                  file=sys.stderr, flush=True)

    grains = Grains(radius=args.radius)
    packing = generate_packing(args.grains, args.seed, grains, progress=progress)
    packing.save(out)
    print(packing.summary())
    print(f"wrote {out} in {time.perf_counter() - start:.1f} s")
    return 0


def _cmd_convert(args) -> int:
    from .io.formats import write_packing
    packing = _load(args.input)
    write_packing(packing, args.output)
    print(f"wrote {args.output} ({packing.n_grains} grains)")
    return 0


def _cmd_petsc(args) -> int:
    from ._petsc import petsc_info
    for k, v in petsc_info().items():
        print(f"{k}: {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    p = argparse.ArgumentParser(
        prog="granslepc",
        description="Damped vibrations of granular packings (DEM packings, Hertz-Mindlin "
                    "linear dynamics, complex normal modes with PETSc/SLEPc).")
    p.add_argument("--version", action="version", version=f"granslepc {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress of library code")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser("paper", help="the main job: reproduce the seed paper on the shipped "
                                     "default packing (now: load it and print its summary)")
    s.add_argument("--packing", help="packing file (default: the shipped N = 400 packing)")
    s.set_defaults(func=_cmd_paper)

    s = sub.add_parser("info", help="print the summary of a packing file")
    s.add_argument("file", help="packing file (.h5, .xyz/.extxyz, LAMMPS .data/.dump)")
    s.set_defaults(func=_cmd_info)

    s = sub.add_parser("pack", help="make a packing with the built-in DEM (the paper's protocol)")
    s.add_argument("--grains", type=int, required=True, help="number of mobile grains")
    s.add_argument("--seed", type=int, required=True, help="random seed (same seed, same packing)")
    s.add_argument("--out", required=True, help="output HDF5 file")
    s.add_argument("--radius", type=float, default=1e-3, help="grain radius in m (default 1e-3)")
    s.add_argument("--progress-interval", type=float, default=2.0, metavar="SECONDS",
                   help="minimum time between progress lines (default 2)")
    s.set_defaults(func=_cmd_pack)

    s = sub.add_parser("convert", help="convert a packing between formats "
                                       "(.h5, .xyz/.extxyz, .vtp; LAMMPS input)")
    s.add_argument("input")
    s.add_argument("output")
    s.set_defaults(func=_cmd_convert)

    s = sub.add_parser("petsc", help="show the PETSc/SLEPc build in use")
    s.set_defaults(func=_cmd_petsc)
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 success, 2 error, 141 closed pipe)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except BrokenPipeError:  # output piped into e.g. head: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (GranslepcError, OSError) as exc:
        print(f"granslepc {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
