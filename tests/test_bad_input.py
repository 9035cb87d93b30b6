"""Bad input across the API and the command line: a clear error, and nothing left on disk.

Each row of the tables is one kind of bad input (non-finite numbers, wrong
shapes and types, empty sets, impossible parameters, wrong or damaged files,
units wrong by orders of magnitude, contradictory options). Each must raise the
granslepc error named in the row (a :class:`GranslepcError`, never a bare
``ValueError``/``TypeError``/``AttributeError`` from deep inside) whose message
names the problem (the row's regular expression), and leave no file behind:
the directory the call may write to is empty afterwards, and the shared input
files are unchanged. The command-line rows must exit with status 2 and print
one ``granslepc <command>: error: ...`` line naming the problem, no traceback.

Rows marked ``defect`` are known to fail today: strict xfails, so that they
turn into failures the moment the defect is fixed (and the mark must go).
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass

import h5py
import numpy as np
import pytest

import granslepc
from granslepc import Grains, GranslepcError, InputError, Packing, PackingFileError, cli
from granslepc.dem import ProtocolSettings, generate_packing
from granslepc.io import integrity
from granslepc.io.formats import read_lammps_data, read_packing, write_packing
from granslepc.model import Damping, LinearModel
from granslepc.modes import damped_estimate, solve_modes, undamped_modes
from granslepc.problem import QuadraticEigenproblem

# Owners of the modules where the xfailed defects live (for the reasons below).
MODES = "input validation in granslepc.modes"
PROBLEM = "input validation in granslepc/problem.py"
MODEL = "input validation in granslepc/model.py"


@dataclass(frozen=True)
class Bad:
    """One kind of bad input: ``call(files, out)`` must raise ``error`` matching ``match``."""

    kind: str
    call: object
    error: type
    match: str
    defect: str | None = None  # known defect: strict xfail with this reason


def _one(**changes):
    """A valid one-grain packing with some fields replaced (raw, unvalidated)."""
    fields = dict(positions=[[0.5e-2, 0.5e-2, 0.5e-2]], radii=[1e-3], fixed=[False],
                  box=[1e-2, 1e-2, 1e-2])
    fields.update(changes)
    return Packing(**fields)


# ----------------------------------------------------------------------------- shared inputs
@pytest.fixture(scope="module")
def n14():
    return granslepc.data.packing("N14")


@pytest.fixture(scope="module")
def model(n14):
    """Frictionless N = 14 with proportional damping (n = 42): every solve takes milliseconds."""
    return LinearModel.from_packing(n14, damping=Damping("proportional", 1e-7))


@pytest.fixture(scope="module")
def problem(model):
    return QuadraticEigenproblem.from_model(model)


@pytest.fixture(scope="module")
def files(tmp_path_factory, n14):
    """A directory of input files, good and bad, shared by all rows (and never changed)."""
    d = tmp_path_factory.mktemp("inputs")
    good = d / "good.h5"
    n14.save(good)
    raw = good.read_bytes()
    (d / "random.h5").write_bytes(np.random.default_rng(1).bytes(4096))
    (d / "text.h5").write_text("positions 0 0 0\n")
    (d / "empty.h5").write_bytes(b"")
    (d / "truncated.h5").write_bytes(raw[: len(raw) // 2])
    with h5py.File(d / "other.h5", "w") as f:
        f["x"] = 1.0
    variants = {
        "newer.h5": lambda f: f.attrs.__setitem__("schema_version", 99),
        "incomplete.h5": lambda f: f.attrs.__delitem__("complete"),
        "no_positions.h5": lambda f: f.__delitem__("positions"),
        "nan_position.h5": lambda f: f["positions"].__setitem__((0, 0), np.nan),
        "short_radii.h5": lambda f: (f.__delitem__("radii"), f.create_dataset("radii",
                                                                                data=np.ones(3))),
        "bad_grains.h5": lambda f: f["grains"].attrs.__setitem__("density", -1.0),
    }
    for name, change in variants.items():
        (d / name).write_bytes(raw)
        with h5py.File(d / name, "a") as f:
            change(f)
        integrity.seal(d / name)  # written so by a program that seals it: the checks behind
    (d / "unsealed_edit.h5").write_bytes(raw)  # changed by another program: the seal breaks
    with h5py.File(d / "unsealed_edit.h5", "a") as f:
        f.attrs["schema_version"] = 99
    # one byte of the stored positions changed: a file that reads as valid but is not
    with h5py.File(good, "r") as f:
        offset = f["positions"].id.get_offset()
    damaged = bytearray(raw)
    damaged[offset] ^= 0x5A  # lowest byte of x of grain 0: a tiny, plausible change
    (d / "damaged_positions.h5").write_bytes(bytes(damaged))
    (d / "truncated.xyz").write_text(
        '3\nLattice="1 0 0 0 1 0 0 0 1" Properties=species:S:1:pos:R:3\nA 0.1 0.1 0.1\n')
    (d / "empty.xyz").write_text("")
    (d / "no_box.data").write_text("LAMMPS data file\n\n3 atoms\n1 atom types\n")
    (d / "zero_atoms.data").write_text("LAMMPS data file\n\n0 atoms\n1 atom types\n"
                                       "0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n")
    (d / "packing.csv").write_text("x,y,z,r\n")
    os.chmod(d, 0o555)  # the rows may not write here (root ignores it: checked below too)
    return d


def _snapshot(directory):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in directory.iterdir()}


# ----------------------------------------------------------------------------- API rows
def _f(name):
    """``files / name`` as a call argument."""
    return lambda files, out: files / name


I4 = np.eye(4)
K4 = np.diag([1.0, 2.0, 3.0, 4.0])
K4_INF = np.diag([1.0, 2.0, np.inf, 4.0])
# a message about a bad target names it and says what a target must be
TARGET = r"target[^.\n]*(finite|number|frequency)"

API = [
    # -- non-finite numbers
    Bad("Packing: NaN position", lambda files, out: _one(positions=[[np.nan, 0.0, 0.0]]),
        InputError, r"positions of grain 0 is not finite"),
    Bad("Packing: infinite radius", lambda files, out: _one(radii=[np.inf]),
        InputError, r"radii of grain 0 is not finite"),
    Bad("Packing: infinite gravity", lambda files, out: _one(gravity=[0, 0, -np.inf]),
        InputError, r"gravity must be finite"),
    Bad("Grains: NaN Poisson ratio", lambda files, out: Grains(poisson_ratio=np.nan),
        InputError, r"poisson_ratio"),
    Bad("Damping: NaN xi", lambda files, out: Damping("contact", np.nan),
        InputError, r"xi must be finite"),
    Bad("from_matrices: infinite entry of K", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, None, K4_INF),
        InputError, r"K has non-finite entries"),
    Bad("from_matrices: NaN xi declared", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, 0.1 * K4, K4, xi=np.nan),
        InputError, r"xi"),
    Bad("generate_packing: infinite target pressure", lambda files, out:
        generate_packing(5, 1, target_pressure=np.inf), InputError, r"target_pressure"),
    Bad("solve_modes: NaN target (dense)", lambda files, out, problem:
        solve_modes(problem, nev=3, target=np.nan, method="dense"), InputError, TARGET),
    Bad("solve_modes: infinite target (pep)", lambda files, out, problem:
        solve_modes(problem, nev=3, target=np.inf, method="pep"), InputError, TARGET),
    Bad("solve_modes: NaN window end", lambda files, out, problem:
        solve_modes(problem, window=(np.nan, 2e4)), InputError, r"window must be \(a, b\)"),
    Bad("solve_modes: NaN tol", lambda files, out, problem:
        solve_modes(problem, method="dense", tol=np.nan), InputError, r"tol must be in"),
    Bad("undamped_modes: NaN target", lambda files, out, problem:
        undamped_modes(problem, nev=1, target=np.nan), InputError, r"target must be"),
    Bad("wall_force: NaN frequency", lambda files, out, model: model.wall_force(np.nan),
        InputError, r"omega"),
    # -- wrong shapes
    Bad("Packing: positions (n, 2)", lambda files, out: _one(positions=[[0.5e-2, 0.5e-2]]),
        InputError, r"positions must have shape \(n_grains, 3\)"),
    Bad("Packing: radii of another length", lambda files, out: _one(radii=[1e-3, 1e-3]),
        InputError, r"radii must have shape \(1,\)"),
    Bad("from_matrices: non-square M", lambda files, out:
        QuadraticEigenproblem.from_matrices(np.ones((3, 4)), None, np.ones((3, 4))),
        InputError, r"M must be square"),
    Bad("from_matrices: K of another size", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, None, np.eye(3)),
        InputError, r"same shape; K is \(3, 3\)"),
    Bad("from_matrices: B of another size", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, np.eye(3), K4),
        InputError, r"same shape; B is \(3, 3\)"),
    Bad("from_matrices: 1-d M", lambda files, out:
        QuadraticEigenproblem.from_matrices(np.ones(4), None, K4),
        InputError, r"M must be a 2-d matrix"),
    Bad("solve_modes: window of three numbers", lambda files, out, problem:
        solve_modes(problem, window=(1.0, 2.0, 3.0)), InputError, r"window[^.\n]*\(a, b\)"),
    Bad("to_grains: vector of the wrong length", lambda files, out, model:
        model.to_grains(np.zeros(3)), InputError, r"x must have shape \(42,\)"),
    Bad("damped_estimate: vectors of the wrong length", lambda files, out, problem:
        damped_estimate(problem, np.zeros(3)), InputError, r"shape|rows|length"),
    # -- wrong types
    Bad("Packing: positions are strings", lambda files, out: _one(positions=[["a", "b", "c"]]),
        InputError, r"positions must be numeric"),
    Bad("Packing: fixed are fractions", lambda files, out: _one(fixed=[0.5]),
        InputError, r"fixed must be booleans"),
    Bad("Packing: grains a dict", lambda files, out: _one(grains={}),
        InputError, r"grains must be a Grains"),
    Bad("Packing: metadata value a list", lambda files, out: _one(metadata={"seed": [1]}),
        InputError, r"metadata\['seed'\]"),
    Bad("Grains: modulus a string", lambda files, out: Grains(shear_modulus="161e9"),
        InputError, r"shear_modulus must be a finite positive number"),
    Bad("Damping: xi a string", lambda files, out: Damping("contact", "1e-7"),
        InputError, r"xi must be a number of seconds"),
    Bad("generate_packing: fractional grain count", lambda files, out: generate_packing(2.5, 1),
        InputError, r"n_grains must be a positive integer"),
    Bad("generate_packing: settings a dict", lambda files, out:
        generate_packing(5, 1, settings={}), InputError, r"settings must be a ProtocolSettings"),
    Bad("LinearModel: damping a float", lambda files, out, n14:
        LinearModel.from_packing(n14, damping=1e-7), InputError, r"damping must be a Damping"),
    Bad("LinearModel: packing None", lambda files, out: LinearModel.from_packing(None),
        InputError, r"[Pp]acking"),
    Bad("QuadraticEigenproblem.from_model: None", lambda files, out:
        QuadraticEigenproblem.from_model(None), InputError, r"LinearModel|model"),
    Bad("from_matrices: entries are strings", lambda files, out:
        QuadraticEigenproblem.from_matrices([["a"]], None, [["b"]]), InputError, r"M"),
    Bad("from_matrices: frequency_unit a string", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, None, K4, frequency_unit="1"),
        InputError, r"frequency_unit"),
    Bad("solve_modes: an array instead of a problem", lambda files, out:
        solve_modes(np.eye(3)), InputError, r"needs a QuadraticEigenproblem"),
    Bad("solve_modes: target a word", lambda files, out, problem:
        solve_modes(problem, nev=2, target="abc"), InputError, TARGET),
    Bad("solve_modes: tol a word", lambda files, out, problem:
        solve_modes(problem, method="dense", tol="x"), InputError,
        r"tol[^.\n]*(number|in \(0, 1\))"),
    Bad("solve_modes: nev a bool", lambda files, out, problem:
        solve_modes(problem, nev=True, target=3e4), InputError, r"nev"),
    Bad("solve_modes: vectors a word", lambda files, out, problem:
        solve_modes(problem, method="dense", vectors="no"), InputError, r"vectors"),
    Bad("solve_modes: errors a word", lambda files, out, problem:
        solve_modes(problem, method="dense", vectors=False, errors="no"), InputError,
        r"errors"),
    Bad("solve_modes: errors=False with the vectors kept", lambda files, out, problem:
        solve_modes(problem, method="dense", errors=False), InputError,
        r"errors=False needs vectors=False"),
    Bad("solve_modes: solver_parameters a list", lambda files, out, problem:
        solve_modes(problem, nev=2, target=3e4, method="pep", solver_parameters=[1, 2]),
        InputError, r"solver_parameters"),
    Bad("write_packing: not a Packing", lambda files, out: write_packing("x", out / "p.h5"),
        InputError, r"expected a Packing, got str"),
    # -- empty sets
    Bad("Packing: no grains", lambda files, out: _one(positions=np.zeros((0, 3)), radii=[],
                                                      fixed=[]),
        InputError, r"Packing is empty"),
    Bad("from_matrices: 0 x 0 matrices", lambda files, out:
        QuadraticEigenproblem.from_matrices(np.zeros((0, 0)), None, np.zeros((0, 0))),
        InputError, r"empty|no degrees of freedom|n = 0"),
    Bad("LinearModel: every grain a wall", lambda files, out, n14:
        LinearModel.from_packing(n14.replace(fixed=np.ones(n14.n_grains, bool))),
        InputError, r"nothing to linearize"),
    Bad("read: LAMMPS data with 0 atoms", lambda files, out: read_packing(files / "zero_atoms"
                                                                           ".data"),
        InputError, r"declares 0 atoms"),
    Bad("read: empty extended XYZ", lambda files, out: read_packing(files / "empty.xyz"),
        PackingFileError, r"empty.xyz is empty"),
    Bad("read: empty HDF5 file", lambda files, out: read_packing(files / "empty.h5"),
        PackingFileError, r"empty.h5 is empty"),
    # -- impossible parameters
    Bad("Packing: negative radius", lambda files, out: _one(radii=[-1e-3]),
        InputError, r"radii of grain 0 is not positive"),
    Bad("Packing: grain outside the box", lambda files, out: _one(positions=[[2.0, 0, 0]]),
        InputError, r"grain 0 .* lies outside the box"),
    Bad("Packing: periodic box narrower than a grain", lambda files, out:
        _one(positions=[[0.5e-3, 0.5e-3, 0.5e-2]], box=[1e-3, 1e-3, 1e-2]),
        InputError, r"periodic axis x .* not longer than the largest grain diameter"),
    Bad("Grains: Poisson ratio 0.5", lambda files, out: Grains(poisson_ratio=0.5),
        InputError, r"poisson_ratio must lie in \(-1, 0.5\)"),
    Bad("generate_packing: negative friction", lambda files, out: generate_packing(5, 1, mu=-1),
        InputError, r"mu must be a number >= 0"),
    Bad("generate_packing: polydispersity 0.9", lambda files, out:
        generate_packing(5, 1, polydispersity=0.9), InputError, r"polydispersity must be below"),
    Bad("ProtocolSettings: insertion fraction 0.6", lambda files, out:
        ProtocolSettings(initial_packing_fraction=0.6), InputError, r"below 0.45"),
    Bad("from_matrices: M not positive definite", lambda files, out:
        QuadraticEigenproblem.from_matrices(np.ones((4, 4)), None, K4),
        InputError, r"M must be positive definite"),
    Bad("from_matrices: K not symmetric", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, None, K4 + np.triu(np.ones((4, 4)), 1)),
        InputError, r"K is not symmetric"),
    Bad("from_matrices: complex damping", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, 1j * I4, K4), InputError, r"B must be real"),
    Bad("from_matrices: declared xi that does not hold", lambda files, out:
        QuadraticEigenproblem.from_matrices(I4, 0.1 * K4, K4, xi=0.2),
        InputError, r"B is not xi\*K"),
    Bad("solve_modes: nev 0", lambda files, out, problem: solve_modes(problem, nev=0, target=3e4),
        InputError, r"nev must be a positive integer"),
    Bad("solve_modes: more modes than the problem has", lambda files, out, problem:
        solve_modes(problem, nev=10 * problem.n, target=3e4), InputError, r"exceeds"),
    Bad("solve_modes: tol 2", lambda files, out, problem:
        solve_modes(problem, method="dense", tol=2.0), InputError, r"tol must be in \(0, 1\)"),
    Bad("solve_modes: window upside down", lambda files, out, problem:
        solve_modes(problem, window=(3e4, 2e4)), InputError, r"0 < a < b"),
    Bad("solve_modes: negative window_nev", lambda files, out, problem:
        solve_modes(problem, window=(2e4, 3e4), method="pep",
                    window_nev=-3), InputError, r"window_nev"),
    Bad("solve_modes: unknown PEP type", lambda files, out, problem:
        solve_modes(problem, nev=2, target=3e4, method="pep",
                    solver_parameters={"pep_type": "bogus"}), InputError, r"pep_type 'bogus'"),
    Bad("solve_modes: window in an overdamped problem", lambda files, out, model:
        solve_modes(model.with_xi(1.0), window=(2e4, 3e4)), InputError, r"every mode is "
                                                                         r"overdamped"),
    Bad("undamped_modes: nev 0", lambda files, out, problem:
        undamped_modes(problem, nev=0, target=3e4), InputError, r"nev must be in \[1, n = 42\]"),
    Bad("LinearModel: NaN regularization", lambda files, out, n14:
        LinearModel.from_packing(n14, rattlers="keep", regularization=np.nan),
        InputError, r"regularization must be a finite number"),
    Bad("data: an unknown shipped packing", lambda files, out: granslepc.data.packing("N999"),
        InputError, r"no shipped packing 'N999'; shipped: N14, N400"),
    # -- unknown option values
    Bad("LinearModel: friction 'sticky'", lambda files, out, n14:
        LinearModel.from_packing(n14, friction="sticky"), InputError, r"unknown friction"),
    Bad("LinearModel: rattlers 'drop'", lambda files, out, n14:
        LinearModel.from_packing(n14, rattlers="drop"), InputError, r"unknown rattlers option"),
    Bad("Damping: model 'viscous'", lambda files, out: Damping("viscous", 1e-7),
        InputError, r"unknown damping model 'viscous'"),
    Bad("solve_modes: method 'foo'", lambda files, out, problem:
        solve_modes(problem, method="foo"), InputError, r"method must be"),
    Bad("solve_modes: on_inaccurate 'ignore'", lambda files, out, problem:
        solve_modes(problem, method="dense", on_inaccurate="ignore"),
        InputError, r"on_inaccurate must be"),
    Bad("solve_modes: window_count 'bogus'", lambda files, out, problem:
        solve_modes(problem, window=(2e4, 3e4), window_count="bogus"),
        InputError, r"window_count must be"),
    Bad("solve_modes: misspelt solver parameter", lambda files, out, problem:
        solve_modes(problem, nev=2, target=3e4, method="pep",
                    solver_parameters={"pep_tipe": "toar"}), InputError, r"pep_tipe"),
    Bad("export: format 'csv'", lambda files, out, model: model.export(out / "m", format="csv"),
        InputError, r"unknown export format 'csv'"),
    # -- wrong or damaged files
    Bad("read: missing file", lambda files, out: read_packing(files / "missing.h5"),
        PackingFileError, r"missing.h5 does not exist"),
    Bad("read: random bytes", lambda files, out: read_packing(files / "random.h5"),
        PackingFileError, r"random.h5 is not a readable HDF5 file"),
    Bad("read: a text file named .h5", lambda files, out: read_packing(files / "text.h5"),
        PackingFileError, r"text.h5 is not a readable HDF5 file"),
    Bad("read: truncated HDF5", lambda files, out: read_packing(files / "truncated.h5"),
        PackingFileError, r"truncated.h5 is damaged \(truncated\)"),
    Bad("read: edited by another program", lambda files, out:
        read_packing(files / "unsealed_edit.h5"), PackingFileError,
        r"unsealed_edit.h5 is damaged"),
    Bad("read: HDF5 of another program", lambda files, out: read_packing(files / "other.h5"),
        PackingFileError, r"not a granslepc packing file"),
    Bad("read: a newer schema", lambda files, out: read_packing(files / "newer.h5"),
        PackingFileError, r"schema_version 99"),
    Bad("read: unfinished write", lambda files, out: read_packing(files / "incomplete.h5"),
        PackingFileError, r"incomplete"),
    Bad("read: dataset missing", lambda files, out: read_packing(files / "no_positions.h5"),
        PackingFileError, r"lacks .*positions"),
    Bad("read: NaN position in the file", lambda files, out:
        read_packing(files / "nan_position.h5"), PackingFileError, r"not finite"),
    Bad("read: radii of the wrong length in the file", lambda files, out:
        read_packing(files / "short_radii.h5"), PackingFileError, r"radii must have shape"),
    Bad("read: invalid grain material in the file", lambda files, out:
        read_packing(files / "bad_grains.h5"), PackingFileError, r"bad_grains.h5.*density"),
    Bad("read: damaged bytes in the positions", lambda files, out:
        read_packing(files / "damaged_positions.h5"), PackingFileError,
        r"damaged_positions.h5 is damaged"),
    Bad("read: unknown extension", lambda files, out: read_packing(files / "packing.csv"),
        InputError, r"cannot tell the format of .*packing.csv"),
    Bad("read: truncated extended XYZ", lambda files, out: read_packing(files / "truncated.xyz"),
        PackingFileError, r"truncated.xyz, line 4: expected 3 atom lines"),
    Bad("read: LAMMPS header without a box", lambda files, out:
        read_packing(files / "no_box.data"), PackingFileError, r"no 'xlo xhi' line"),
    # -- units wrong by orders of magnitude
    Bad("LinearModel: positions in mm, radii in m", lambda files, out, n14:
        LinearModel.from_packing(n14.replace(positions=n14.positions * 1e3, box=n14.box * 1e3)),
        InputError, r"no contacts"),
    Bad("LinearModel: radii 1.5 times too large", lambda files, out, n14:
        LinearModel.from_packing(n14.replace(radii=n14.radii * 1.5)),
        InputError, r"overlap by .* more than 0.1 of the smaller radius"),
    Bad("solve_modes: window in krad/s", lambda files, out, problem:
        solve_modes(problem, window=(20.0, 25.0)), InputError, r"holds no mode"),
    Bad("generate_packing: pressure 1e9 times too high", lambda files, out:
        generate_packing(5, 1, target_pressure=5e12), InputError, r"unreachable"),
    Bad("read LAMMPS: negative length_scale", lambda files, out:
        read_lammps_data(files / "zero_atoms.data", length_scale=-1e-3),
        InputError, r"length_scale must be a finite positive number"),
    # -- contradictory options
    Bad("solve_modes: nev and a window", lambda files, out, problem:
        solve_modes(problem, nev=3, target=3e4, window=(2e4, 3e4)), InputError, r"not both"),
    Bad("solve_modes: target without nev", lambda files, out, problem:
        solve_modes(problem, target=3e4), InputError, r"target needs nev"),
    Bad("solve_modes: nev without target", lambda files, out, problem:
        solve_modes(problem, nev=3), InputError, r"nev needs a target"),
    Bad("solve_modes: inertia count with contact damping", lambda files, out, model:
        solve_modes(model.with_damping(Damping("contact", 1e-7)), window=(2e4, 3e4),
                    method="pep", window_count="inertia"),
        InputError, r"'inertia' needs proportional damping"),
    Bad("LinearModel: regularization with rattlers removed", lambda files, out, n14:
        LinearModel.from_packing(n14, regularization=1e-8), InputError,
        r"regularization applies to kept rattlers only"),
    Bad("read: reader options for an HDF5 file", lambda files, out:
        read_packing(files / "good.h5", fixed_types=(2,)), InputError,
        r"HDF5 packing files take no reader options"),
    Bad("write: writer options for an HDF5 file", lambda files, out, n14:
        write_packing(n14, out / "p.h5", binary=True), InputError,
        r"HDF5 packing files take no writer options"),
    Bad("write: into a missing directory", lambda files, out, n14:
        n14.save(out / "missing" / "p.h5"), InputError, r"directory .*missing does not exist"),
    Bad("write: unknown extension", lambda files, out, n14: write_packing(n14, out / "p.csv"),
        InputError, r"cannot tell the format of .*p.csv"),
]


def _params(rows):
    return [pytest.param(r, id=r.kind, marks=() if r.defect is None else
                         pytest.mark.xfail(strict=True, reason=r.defect)) for r in rows]


@pytest.mark.parametrize("row", _params(API))
def test_bad_input_api(row, files, tmp_path, request):
    names = row.call.__code__.co_varnames[:row.call.__code__.co_argcount]
    extra = [request.getfixturevalue(n) for n in names[2:]]
    before = _snapshot(files)
    with pytest.raises(row.error) as info:
        row.call(files, tmp_path, *extra)
    assert isinstance(info.value, GranslepcError), type(info.value)
    assert re.search(row.match, str(info.value)), str(info.value)
    assert _snapshot(files) == before
    assert list(tmp_path.iterdir()) == []


def test_the_tables_cover_enough_kinds():
    # at least 25 distinct kinds of bad input pass today (rows with known defects excluded)
    assert len({r.kind for r in API if r.defect is None}) >= 25
    assert len({r.kind for r in API}) == len(API)


# ----------------------------------------------------------------------------- CLI rows
@dataclass(frozen=True)
class BadCli:
    """One bad command line: exit status 2 and an error line matching ``match``."""

    kind: str
    args: tuple  # "{files}" and "{out}" are replaced by the directories
    match: str
    defect: str | None = None


CLI = [
    BadCli("info: missing file", ("info", "{files}/missing.h5"), r"missing.h5 does not exist"),
    BadCli("info: random bytes", ("info", "{files}/random.h5"), r"not a readable HDF5 file"),
    BadCli("info: unknown extension", ("info", "{files}/packing.csv"), r"cannot tell the format"),
    BadCli("info: no file given", ("info",), r"the following arguments are required: file"),
    BadCli("info: invalid grain material", ("info", "{files}/bad_grains.h5"),
           r"bad_grains.h5.*density"),
    BadCli("info: damaged positions", ("info", "{files}/damaged_positions.h5"),
           r"damaged_positions.h5 is damaged"),
    BadCli("paper: a data directory without the packings", ("paper", "--data-dir", "{files}",
                                                             "--out-dir", "{out}/p"),
           r"has no packing_N14.h5"),
    BadCli("pack: zero grains", ("pack", "--grains", "0", "--seed", "1", "--out", "{out}/p.h5"),
           r"n_grains must be a positive integer, got 0"),
    BadCli("pack: negative seed", ("pack", "--grains", "5", "--seed", "-1", "--out",
                                   "{out}/p.h5"), r"seed must be a non-negative integer"),
    BadCli("pack: grain count a word", ("pack", "--grains", "abc", "--seed", "1", "--out",
                                        "{out}/p.h5"), r"--grains: invalid int value: 'abc'"),
    BadCli("pack: NaN radius", ("pack", "--grains", "5", "--seed", "1", "--radius-m", "nan",
                                "--out", "{out}/p.h5"), r"--radius-m: must be finite and > 0"),
    BadCli("pack: negative radius", ("pack", "--grains", "5", "--seed", "1",
                                     "--radius-m=-1e-3", "--out", "{out}/p.h5"),
           r"--radius-m: must be finite and > 0"),
    BadCli("pack: output not HDF5", ("pack", "--grains", "5", "--seed", "1", "--out",
                                     "{out}/p.txt"), r"p.txt must end in .h5"),
    BadCli("pack: output in a missing directory", ("pack", "--grains", "5", "--seed", "1",
                                                   "--out", "{out}/no/p.h5"), r"does not exist"),
    BadCli("convert: unknown output format", ("convert", "{files}/good.h5", "{out}/p.csv"),
           r"cannot tell the format of .*p.csv"),
    BadCli("convert: damaged input", ("convert", "{files}/truncated.h5", "{out}/p.xyz"),
           r"truncated.h5 is damaged \(truncated\)"),
    BadCli("convert: truncated text input", ("convert", "{files}/truncated.xyz", "{out}/p.h5"),
           r"line 4: expected 3 atom lines"),
    BadCli("convert: output in a missing directory", ("convert", "{files}/good.h5",
                                                      "{out}/no/p.xyz"), r"does not exist"),
    BadCli("unknown subcommand", ("bogus",), r"invalid choice: 'bogus'"),
]


@pytest.mark.parametrize("row", [pytest.param(r, id=r.kind, marks=() if r.defect is None else
                                              pytest.mark.xfail(strict=True, reason=r.defect))
                                 for r in CLI])
def test_bad_input_cli(row, files, tmp_path, capsys):
    args = [a.format(files=files, out=tmp_path) for a in row.args]
    before = _snapshot(files)
    try:
        status = cli.main(args)
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1 and lines[0].startswith("granslepc"), err
    assert re.search(row.match, lines[0]), err
    assert _snapshot(files) == before
    assert list(tmp_path.iterdir()) == []
