"""The ``granslepc`` command line.

Subcommands (``granslepc COMMAND --help`` shows each one's options and an example)::

    granslepc pack     --grains N --seed S --out FILE     a packing with the built-in DEM
    granslepc modes    PACKING --xi-ms XI... --out CAT    complex modes at each xi -> catalog
    granslepc trace    PACKING --xi-ms LO HI --out CAT    mode trajectories in xi -> catalog
    granslepc effmass  PACKING --xi-ms XI --omega-rad-s LO HI --out CAT   effective mass
    granslepc shake    PACKING --xi-ms XI --omega-rad-s W... --out CAT    DEM shaking
    granslepc paper    [--out-dir DIR]                    the paper's catalog and figures
    granslepc figures  CAT --out DIR                      the seven figures from a catalog
    granslepc info     FILE                               what a packing or catalog holds
    granslepc export   FILE --out NAME.xdmf               packing and mode shapes for ParaView
    granslepc convert  IN OUT                             between packing formats
    granslepc petsc                                       the PETSc/SLEPc in use

Bad input exits with status 2 and one line naming the problem; output paths
are checked before any computing; no command leaves a half-written file
behind. PETSc/SLEPc options with the project prefix pass through, e.g.
``-gs_modes_pep_type toar`` or ``-gs_trace_ksp_type preonly``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from pathlib import Path

from . import __version__, data
from .errors import GranslepcError, InputError

__all__ = ["main", "build_parser", "default_packing_path", "DATA_DIR", "split_petsc_options",
           "insert_petsc_options", "PETSC_PREFIX"]

DATA_DIR = data.DIRECTORY
#: Prefix of the PETSc/SLEPc options the command line passes through.
PETSC_PREFIX = "-gs_"
PACKING_HELP = ("packing file (.h5, .xyz/.extxyz, LAMMPS .data/.dump), or the name of a "
                "shipped packing: N14, N400")


def default_packing_path(n_mobile: int = 400) -> Path:
    """Path of a shipped packing (``granslepc/data/packing_N{n_mobile}.h5``)."""
    return data.packing_path(f"N{n_mobile}")


class _BadUsage(Exception):
    """A command-line error found by the parser (printed as one line, exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _BadUsage(f"{self.prog}: error: {message}")


# =============================================================================
# helpers
# =============================================================================

def split_petsc_options(argv):
    """Separate ``-gs_name [value]`` PETSc options from the rest of ``argv``.

    Returns ``(rest, options)`` with options a list of ``(name, value or None)``,
    names without the leading dash.
    """
    rest, options = [], []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok.startswith(PETSC_PREFIX) and len(tok) > len(PETSC_PREFIX):
            value = None
            if i + 1 < len(argv) and not _is_option(argv[i + 1]):
                value = argv[i + 1]
                i += 1
            options.append((tok[1:], value))
        else:
            rest.append(tok)
        i += 1
    return rest, options


def _is_option(tok):
    if not tok.startswith("-"):
        return False
    try:
        float(tok)
        return False  # a negative number is a value
    except ValueError:
        return True


def insert_petsc_options(options):
    """Put ``(name, value)`` pairs into the PETSc options database (the solvers read it)."""
    if not options:
        return
    from ._petsc import PETSc

    db = PETSc.Options()
    for name, value in options:
        db.setValue(name, "" if value is None else value)


def _check_output(path, suffixes, *, exist="replace"):
    """Check an output path before computing: directory, permission, suffix, existence.

    suffixes: allowed suffixes (None: any). exist: "replace" (an existing file is
    replaced at the end), "refuse" (it must not exist), "any" (resume allowed).
    """
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise InputError(f"output {path} must end in {' or '.join(suffixes)}")
    directory = path.parent
    if not directory.is_dir():
        raise InputError(f"cannot write {path}: directory {directory} does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {path}: directory {directory} is not writable")
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a directory")
    if path.exists():
        if exist == "refuse":
            raise InputError(f"{path} exists: pass --resume to finish it, or --force to start "
                             "it again")
        if not os.access(path, os.W_OK):
            raise InputError(f"cannot replace {path}: it is not writable")
    return path


def _catalog_output(args):
    exist = "any" if args.resume or args.force else "refuse"
    return _check_output(args.out, (".h5", ".hdf5"), exist=exist)


def _progress(desc, quiet, unit="unit"):
    """A tqdm bar over units of work, as a ``progress(done, total)`` callback."""
    if quiet:
        return None
    from tqdm import tqdm

    state = {}

    def update(done, total):
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                                      dynamic_ncols=True, initial=done)
        else:
            bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return update


def _positive(kind=float):
    def convert(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") \
                from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text!r}")
        return v
    convert.__name__ = kind.__name__
    return convert


def _nonnegative(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text!r}")
    return v


def _system(args):
    from .io.formats import format_of
    from .jobs import resolve_packing, system_spec

    path = resolve_packing(args.packing)
    format_of(path)  # a readable format, by name
    if not path.exists():
        raise InputError(f"packing file {path} does not exist")
    return system_spec(path, args.friction, args.damping, args.rattlers)


def _name(args):
    from .jobs import resolve_packing, system_name
    return args.system or system_name(resolve_packing(args.packing))


def _run_job(args, job, desc):
    from . import jobs

    gone = jobs.missing(job)
    if gone:
        raise InputError(f"needs {', '.join(gone)}, which this granslepc ({__version__}) does "
                         "not have yet")
    start = time.perf_counter()
    cat = jobs.run(args.out, job, resume=args.resume, overwrite=args.force,
                   progress=_progress(desc, args.quiet), command_line=args.command_line)
    print(cat.summary())
    print(f"wrote {args.out} in {time.perf_counter() - start:.1f} s")
    return cat


def _kind_of_file(path):
    """"catalog" or "packing" for an existing file (by content for HDF5)."""
    from .io.catalog import FORMAT

    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5") and path.is_file():
        from .errors import PackingFileError
        from .io import integrity
        f, _ = integrity.open_verified(path, PackingFileError, "file")
        with f:
            try:
                fmt = f.attrs.get("format")
            except Exception as exc:  # an unsealed, damaged file
                raise PackingFileError(f"{path} is damaged ({type(exc).__name__}: {exc})") \
                    from None
        if isinstance(fmt, bytes):
            fmt = fmt.decode()
        return "catalog" if fmt == FORMAT else "packing"
    return "packing"


# =============================================================================
# subcommands
# =============================================================================

def _cmd_pack(args) -> int:
    from .dem import generate_packing
    from .grains import Grains

    out = _check_output(args.out, (".h5", ".hdf5"))
    start = time.perf_counter()
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(total=100, desc="insert", unit="%", file=sys.stderr, mininterval=
                   args.progress_interval, bar_format="{desc:<9} {percentage:5.1f}%|{bar}| "
                   "{elapsed} {postfix}")

    def progress(stage, fraction, message=""):
        if bar is not None:
            bar.set_description_str(stage, refresh=False)
            bar.set_postfix_str(message, refresh=False)
            bar.update(100 * fraction - bar.n)
            if args.progress_interval == 0:
                bar.refresh()

    grains = Grains(radius=args.radius_m)
    try:
        packing = generate_packing(args.grains, args.seed, grains, mu=args.mu,
                                   target_pressure=args.pressure_pa,
                                   polydispersity=args.polydispersity, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    packing.save(out)
    print(packing.summary())
    print(f"wrote {out} in {time.perf_counter() - start:.1f} s")
    return 0


def _cmd_modes(args) -> int:
    _catalog_output(args)
    solve = {"method": args.method, "tol": args.tol, "vectors": args.vectors}
    if args.window_rad_s is not None:
        if args.nev is not None or args.target_rad_s is not None:
            raise InputError("give either --window-rad-s or --nev with --target-rad-s")
        if not args.window_rad_s[0] < args.window_rad_s[1]:
            raise InputError(f"--window-rad-s A B needs A < B, got {args.window_rad_s}")
        solve["window"] = list(args.window_rad_s)
    elif (args.nev is None) != (args.target_rad_s is None):
        raise InputError("--nev and --target-rad-s go together")
    elif args.nev is not None:
        solve.update(nev=args.nev, target=args.target_rad_s)
    from .jobs import modes_job
    _run_job(args, modes_job(_name(args), _system(args), [x * 1e-3 for x in args.xi_ms],
                             solve), "mode sets")
    return 0


def _cmd_trace(args) -> int:
    from . import jobs

    _catalog_output(args)
    lo, hi = args.xi_ms
    xi = jobs.xi_grid(lo * 1e-3, hi * 1e-3, args.steps)
    system = _system(args)
    if args.all and args.start_rad_s:
        raise InputError("give either --start-rad-s or --all")
    if not (args.all or args.start_rad_s):
        raise InputError("say which modes to trace: --start-rad-s W... or --all")
    jobs.require("trajectories")
    options = None if args.tol is None else {"tol": args.tol}
    job = jobs.trace_job(_name(args), system, xi, "all" if args.all else args.start_rad_s,
                         args.block, options)
    _run_job(args, job, "traced modes")
    return 0


def _frequencies(args):
    import numpy as np

    w = args.omega_rad_s
    if args.points is None:
        return [float(v) for v in w]
    if len(w) != 2 or not w[0] < w[1]:
        raise InputError("--points needs --omega-rad-s LO HI with LO < HI")
    return [float(v) for v in np.geomspace(w[0], w[1], args.points)]


def _cmd_effmass(args) -> int:
    from . import jobs

    _catalog_output(args)
    system, omega = _system(args), _frequencies(args)
    jobs.require("effective_mass")
    job = jobs.effective_mass_job(_name(args), system, [x * 1e-3 for x in args.xi_ms], omega,
                                  args.method, args.block)
    _run_job(args, job, "frequency blocks")
    return 0


def _cmd_shake(args) -> int:
    from . import jobs

    _catalog_output(args)
    system, omega = _system(args), _frequencies(args)
    jobs.require("shake")
    job = jobs.shake_job(_name(args), system, [x * 1e-3 for x in args.xi_ms], omega,
                         args.amplitude_m)
    _run_job(args, job, "shaken frequencies")
    return 0


def _cmd_paper(args) -> int:
    from . import jobs

    out_dir = Path(args.out_dir)
    if not out_dir.parent.is_dir():
        raise InputError(f"cannot write into {out_dir}: {out_dir.parent} does not exist")
    data = Path(args.data_dir)
    for n in (14, 400):
        if not (data / f"packing_N{n}.h5").exists():
            raise InputError(f"{data} has no packing_N{n}.h5 (the shipped packings)")
    gone = jobs.missing({"tasks": [{"kind": k} for k in jobs.TASK_KINDS]})
    if gone:
        raise InputError(f"the paper's job needs {', '.join(gone)}, which this granslepc "
                         f"({__version__}) does not have yet")
    out_dir.mkdir(exist_ok=True)
    args.out = str(out_dir / "paper.h5")
    _catalog_output(args)
    cat = _run_job(args, jobs.paper_job(data, quick=args.quick), "paper units")
    from .figures import draw_all
    written = draw_all(cat, out_dir / "figures")
    print(f"figures: {', '.join(str(p) for p in written)}")
    return 0


def _cmd_figures(args) -> int:
    from .figures import FIGURES, draw_all
    from .io.catalog import Catalog

    out = Path(args.out)
    if not out.parent.is_dir():
        raise InputError(f"cannot write into {out}: {out.parent} does not exist")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    unknown = sorted(set(args.only or ()) - set(FIGURES))
    if unknown:
        raise InputError(f"no figure {unknown[0]}: the figures are {sorted(FIGURES)}")
    cat = Catalog.open(args.catalog)
    out.mkdir(exist_ok=True)
    written = draw_all(cat, out, only=args.only, formats=tuple(args.format))
    for p in written:
        print(p)
    return 0


def _cmd_info(args) -> int:
    from .jobs import resolve_packing

    args.file = str(resolve_packing(args.file))
    if _kind_of_file(args.file) == "catalog":
        from .io.catalog import Catalog
        print(Catalog.open(args.file).summary())
        return 0
    from .io.formats import read_packing
    packing = read_packing(args.file)
    print(f"packing: {args.file}")
    print(packing.summary())
    return 0


def _cmd_export(args) -> int:
    from . import jobs
    from .io.xdmf import write_mode_shapes

    args.input = str(jobs.resolve_packing(args.input))

    out = _check_output(args.out, (".xdmf",))
    _check_output(out.with_suffix(".h5"), (".h5",))
    modes, xi = [], None
    if _kind_of_file(args.input) == "catalog":
        from .io.catalog import Catalog

        cat = Catalog.open(args.input)
        system = args.system or cat.systems[0]
        packing = cat.packing(system)
        sets = cat.mode_arrays(system)
        if args.target_rad_s is not None:
            raise InputError("--target-rad-s computes modes from a packing; a catalog's "
                             "modes are chosen with --xi-ms and --modes")
        if args.modes:
            if not sets:
                raise InputError(f"{args.input} holds no mode sets for system {system}")
            want = None if args.xi_ms is None else args.xi_ms * 1e-3
            xi, d = sets[0] if want is None else min(sets, key=lambda s: abs(s[0] - want))
            if "vectors" not in d:
                raise InputError(f"the mode set at xi = {xi * 1e3:g} ms holds no eigenvectors; "
                                 "write it with granslepc modes --vectors")
            bad = [k for k in args.modes if not 0 <= k < len(d["omega"])]
            if bad:
                raise InputError(f"mode {bad[0]} does not exist: the set has "
                                 f"{len(d['omega'])} modes (0 to {len(d['omega']) - 1})")
            model = jobs.build_model(packing, cat.job["systems"][system])
            modes = [(d["omega"][k], model.to_grains(d["vectors"][:, k])[0])
                     for k in args.modes]
    else:
        from .io.formats import read_packing

        packing = read_packing(args.input)
        if args.target_rad_s is not None:
            from .modes import solve_modes

            xi = (args.xi_ms or 0.0) * 1e-3
            system = {"packing": args.input, "friction": args.friction,
                      "damping_model": args.damping, "rattlers": args.rattlers}
            model = jobs.build_model(packing, system).with_xi(xi)
            ms = solve_modes(model, nev=args.count, target=args.target_rad_s)
            X = ms.gather_vectors()
            modes = [(ms.omega[k], model.to_grains(X[:, k])[0]) for k in range(len(ms))]
        elif args.modes:
            raise InputError("--modes picks modes of a catalog; from a packing, compute them "
                             "with --target-rad-s (and --count, --xi-ms)")
    xdmf, data = write_mode_shapes(out, packing, modes, xi=xi)
    print(f"wrote {xdmf} and {data}: {packing.n_grains} grains, {len(modes)} mode(s)"
          + "".join(f"\n  mode_{k}: omega = {complex(w):.6g} rad/s" for k, (w, _) in
                    enumerate(modes)))
    return 0


def _cmd_convert(args) -> int:
    from .io.formats import WRITE_FORMATS, format_of, read_packing, write_packing
    from .jobs import resolve_packing

    format_of(args.output, WRITE_FORMATS)
    _check_output(args.output, None)
    packing = read_packing(resolve_packing(args.input))
    write_packing(packing, args.output)
    print(f"wrote {args.output} ({packing.n_grains} grains)")
    return 0


def _cmd_petsc(args) -> int:
    from ._petsc import petsc_info
    for k, v in petsc_info().items():
        print(f"{k}: {v}")
    return 0


# =============================================================================
# the parser
# =============================================================================

def _example(*lines):
    return "example:\n" + "\n".join(f"  {line}" for line in lines)


def _model_options(s, job=True):
    s.add_argument("--friction", choices=("slip", "stick"), default="stick",
                   help="contact model: slip = frictionless (3 dof per grain), stick = "
                        "Mindlin tangential springs (6 dof) (default stick)")
    s.add_argument("--damping", choices=("contact", "proportional"), default="contact",
                   help="damping model: the paper's contact dashpots, or B = xi K "
                        "(default contact)")
    s.add_argument("--rattlers", choices=("remove", "keep"), default="remove",
                   help="remove rattlers (default) or keep them regularised")
    if job:
        s.add_argument("--system", help="name of the system in the catalog (default: from "
                                        "the packing file name, e.g. N14)")


def _spectrum_options(s):
    s.add_argument("packing", help=PACKING_HELP)
    s.add_argument("--xi-ms", type=_nonnegative, nargs="+", required=True, metavar="XI",
                   help="damping times in ms (one spectrum each)")
    s.add_argument("--omega-rad-s", type=_positive(), nargs="+", required=True,
                   metavar="OMEGA", help="drive frequencies in rad/s, or LO HI with --points")
    s.add_argument("--points", type=_positive(int), help="geometric grid of this many "
                                                          "frequencies from LO to HI")


def _catalog_options(s):
    s.add_argument("--out", required=True, metavar="CATALOG.h5", help="catalog file to write")
    s.add_argument("--resume", action="store_true",
                   help="finish an interrupted catalog (same parameters), or start it")
    s.add_argument("--force", action="store_true", help="replace an existing catalog")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = _Parser(prog="granslepc", formatter_class=fmt,
                description="Damped vibrations of granular packings (DEM packings, "
                            "Hertz-Mindlin linear dynamics, complex normal modes with "
                            "PETSc/SLEPc). PETSc/SLEPc options with the prefix -gs_ pass "
                            "through (e.g. -gs_modes_pep_type toar).",
                epilog=_example("granslepc modes N14 --xi-ms 0.01 0.08 "
                                "--out modes.h5", "granslepc info modes.h5"))
    p.add_argument("--version", action="version", version=f"granslepc {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress of library code")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add(name, help, example, func):
        s = sub.add_parser(name, help=help, description=help, epilog=example,
                           formatter_class=fmt)
        s.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
        s.set_defaults(func=func)
        return s

    s = add("pack", "make a packing with the built-in DEM (the paper's protocol)",
            _example("granslepc pack --grains 14 --seed 3 --out p14.h5"), _cmd_pack)
    s.add_argument("--grains", type=int, required=True, help="number of mobile grains (> 0)")
    s.add_argument("--seed", type=int, required=True, help="random seed (same seed, same "
                                                           "packing)")
    s.add_argument("--out", required=True, metavar="FILE.h5", help="output HDF5 packing file")
    s.add_argument("--radius-m", type=_positive(), default=1e-3,
                   help="grain radius in m (default 1e-3)")
    s.add_argument("--mu", type=_nonnegative, default=0.5,
                   help="friction coefficient of the settling stage (default 0.5)")
    s.add_argument("--pressure-pa", type=_positive(), default=5e3,
                   help="confining pressure of the jammed state, Pa (default 5e3)")
    s.add_argument("--polydispersity", type=_nonnegative, default=0.0,
                   help="radii uniform in R (1 +- p), 0 <= p < 0.9: radius ratio "
                        "(1 + p) / (1 - p), e.g. 0.818 for 1:10 (default 0)")
    s.add_argument("--progress-interval", type=_nonnegative, default=0.5, metavar="SECONDS",
                   help="minimum time between progress updates (default 0.5)")

    s = add("modes", "complex normal modes at each damping time xi, into a catalog",
            _example("granslepc modes N14 --xi-ms 0.001 0.01 0.1 "
                     "--out modes.h5", "granslepc modes N400 --xi-ms 0.06 "
                     "--nev 20 --target-rad-s 6.5e3 --out n400.h5 -gs_modes_pep_type toar"),
            _cmd_modes)
    s.add_argument("packing", help=PACKING_HELP)
    s.add_argument("--xi-ms", type=_nonnegative, nargs="+", required=True, metavar="XI",
                   help="damping times in ms (one mode set each)")
    _catalog_options(s)
    s.add_argument("--method", choices=("auto", "pep", "dense"), default="auto",
                   help="auto (default): dense for small problems, else SLEPc PEP")
    s.add_argument("--nev", type=_positive(int), help="number of modes nearest the target")
    s.add_argument("--target-rad-s", type=_positive(), metavar="OMEGA",
                   help="target frequency in rad/s (with --nev)")
    s.add_argument("--window-rad-s", type=_positive(), nargs=2, metavar=("A", "B"),
                   help="every mode with A <= Re omega <= B, rad/s")
    s.add_argument("--tol", type=_positive(), default=1e-10, help="relative tolerance "
                                                                  "(default 1e-10)")
    s.add_argument("--vectors", action="store_true", help="store the eigenvectors (for "
                                                         "granslepc export)")
    _model_options(s)

    s = add("trace", "trace modes in xi up to critical damping, into a catalog",
            _example("granslepc trace N14 --xi-ms 1e-5 2 --steps 60 --all "
                     "--out traj.h5", "granslepc trace N400 --xi-ms 1e-5 2 "
                     "--start-rad-s 6.5e3 10.2e3 15e3 --out traj400.h5"), _cmd_trace)
    s.add_argument("packing", help=PACKING_HELP)
    s.add_argument("--xi-ms", type=_positive(), nargs=2, required=True, metavar=("LO", "HI"),
                   help="range of damping times in ms (geometric grid)")
    s.add_argument("--steps", type=_positive(int), default=60, help="xi values (default 60)")
    s.add_argument("--start-rad-s", type=_positive(), nargs="+", metavar="OMEGA0",
                   help="undamped frequencies (rad/s) of the modes to trace")
    s.add_argument("--all", action="store_true", help="trace every mode")
    s.add_argument("--block", type=_positive(int), default=1,
                   help="modes per unit of work (default 1)")
    s.add_argument("--tol", type=_positive(), help="tolerance of the trace")
    _catalog_options(s)
    _model_options(s)

    s = add("effmass", "effective mass of the pack on the shaken cup, into a catalog",
            _example("granslepc effmass N400 --xi-ms 0.08 0.8 --omega-rad-s "
                     "200 3e4 --points 300 --out meff.h5"), _cmd_effmass)
    _spectrum_options(s)
    s.add_argument("--method", choices=("direct", "modal"), default="direct",
                   help="direct solves (default) or the modal sum")
    s.add_argument("--block", type=_positive(int), default=50,
                   help="frequencies per unit of work (default 50)")
    _catalog_options(s)
    _model_options(s)

    s = add("shake", "shake the cup in the DEM and measure the effective mass, into a catalog",
            _example("granslepc shake N400 --xi-ms 0.08 --omega-rad-s 2e3 5e3 "
                     "1e4 --out dem.h5"), _cmd_shake)
    _spectrum_options(s)
    s.add_argument("--amplitude-m", type=_positive(), help="cup amplitude in m")
    _catalog_options(s)
    _model_options(s)

    s = add("paper", "the main job: the paper's catalog and seven figures on the shipped "
                     "N = 14 and N = 400 packings",
            _example("granslepc paper --out-dir paper", "granslepc paper --out-dir paper "
                     "--resume"), _cmd_paper)
    s.add_argument("--out-dir", default="paper", help="directory for paper.h5 and figures/ "
                                                      "(default ./paper)")
    s.add_argument("--data-dir", default=str(DATA_DIR), help="where packing_N14.h5 and "
                                                             "packing_N400.h5 are")
    s.add_argument("--quick", action="store_true", help="coarse grids: a smoke run")
    s.add_argument("--resume", action="store_true", help="finish an interrupted run")
    s.add_argument("--force", action="store_true", help="start again from scratch")

    s = add("figures", "draw the paper's seven figures from a catalog (PNG and PDF)",
            _example("granslepc figures paper/paper.h5 --out figs/"), _cmd_figures)
    s.add_argument("catalog", help="catalog file")
    s.add_argument("--out", required=True, metavar="DIR", help="output directory")
    s.add_argument("--only", type=int, nargs="+", metavar="N", help="only these figures (1-7)")
    s.add_argument("--format", nargs="+", choices=("png", "pdf"), default=["png", "pdf"],
                   help="file formats (default png pdf)")

    s = add("info", "what a packing file or a catalog holds",
            _example("granslepc info N400", "granslepc info paper/paper.h5"),
            _cmd_info)
    s.add_argument("file", help="catalog, or " + PACKING_HELP)

    s = add("export", "packing and mode shapes for ParaView (XDMF + HDF5, the mode's "
                      "displacement as a point vector)",
            _example("granslepc export modes.h5 --modes 0 1 --xi-ms 0.01 --out shapes.xdmf",
                     "granslepc export N14 --target-rad-s 1e5 --count 3 "
                     "--xi-ms 0.001 --out n14.xdmf"), _cmd_export)
    s.add_argument("input", help="catalog (modes written with --vectors), or " + PACKING_HELP)
    s.add_argument("--out", required=True, metavar="NAME.xdmf",
                   help="XDMF file (its data go to NAME.h5)")
    s.add_argument("--system", help="system of the catalog (default its first)")
    s.add_argument("--xi-ms", type=_nonnegative, help="damping time in ms (catalog: the "
                                                      "nearest mode set)")
    s.add_argument("--modes", type=int, nargs="+", metavar="K",
                   help="indices of the catalog's modes to export")
    s.add_argument("--target-rad-s", type=_positive(), metavar="OMEGA",
                   help="packing input: compute the modes nearest this frequency, rad/s")
    s.add_argument("--count", type=_positive(int), default=1,
                   help="packing input: how many modes (default 1)")
    _model_options(s, job=False)

    s = add("convert", "convert a packing between formats (.h5, .xyz/.extxyz, .vtp; LAMMPS "
                       "input)", _example("granslepc convert N14 n14.xyz"),
            _cmd_convert)
    s.add_argument("input", help=PACKING_HELP)
    s.add_argument("output", help="file to write (format from its extension)")

    s = add("petsc", "show the PETSc/SLEPc build in use", _example("granslepc petsc"),
            _cmd_petsc)
    return p


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 success, 2 error, 141 closed pipe)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    rest, petsc_options = split_petsc_options(argv)
    try:
        args = parser.parse_args(rest)
    except _BadUsage as exc:
        print(exc, file=sys.stderr)
        return 2
    args.command_line = ["granslepc", *argv]
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        insert_petsc_options(petsc_options)
        status = args.func(args)
        sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
    except BrokenPipeError:  # output piped into e.g. head: not an error of ours
        _drop_stdout()
        return 141
    except (GranslepcError, OSError) as exc:
        _drop_stdout()
        print(f"granslepc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"granslepc {args.command}: interrupted", file=sys.stderr)
        return 130
    return status


def _drop_stdout():
    """Flush stdout, or point it at /dev/null if it cannot be written.

    The interpreter's flush at exit then cannot fail after the error was reported.
    """
    try:
        sys.stdout.flush()
    except OSError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())
