"""Make the shipped packings granslepc/data/packing_N14.h5 and packing_N400.h5.

    python drivers/make_packings.py [--sizes 14 400] [--seed 2026] [--out-dir granslepc/data]

Each file is written atomically by Packing.save; its metadata records the seed,
the protocol parameters, the equilibrium figures and the granslepc version
(granslepc/data/README.md lists them; granslepc.data finds them). Things to
try: another --seed; --mu 0 for a frictionless settling stage; --polydispersity 0.1.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from granslepc import Grains, InputError
from granslepc.data import DIRECTORY
from granslepc.dem import generate_packing

SEED = 2026


def main(sizes=(14, 400), seed: int = SEED, out_dir: str | Path = DIRECTORY, mu: float = 0.5,
         polydispersity: float = 0.0) -> list[Path]:
    """Generate one packing per size and save it as ``out_dir/packing_N{size}.h5``."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise InputError(f"output directory {out_dir} does not exist")
    written = []
    for n in sizes:
        start = time.perf_counter()

        def progress(stage, fraction, message, _n=n, _start=start):
            print(f"[N={_n:4d} {time.perf_counter() - _start:7.1f} s] {stage:<9} "
                  f"{100 * fraction:5.1f}%  {message}", file=sys.stderr, flush=True)

        packing = generate_packing(n, seed, Grains(), mu=mu, polydispersity=polydispersity,
                                   progress=progress)
        path = out_dir / f"packing_N{n}.h5"
        packing.save(path)
        written.append(path)
        print(f"wrote {path} in {time.perf_counter() - start:.1f} s")
        print(packing.summary())
    return written


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[14, 400])
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--out-dir", default=str(DIRECTORY))
    parser.add_argument("--mu", type=float, default=0.5)
    parser.add_argument("--polydispersity", type=float, default=0.0)
    a = parser.parse_args()
    main(a.sizes, a.seed, a.out_dir, a.mu, a.polydispersity)
