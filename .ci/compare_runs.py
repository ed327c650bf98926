#!/usr/bin/env python3
"""Compares the output folders of `mpirun -np N areia run` for several N.

The state files (state_*.csv, particles_*.vtp, the frames, escapes.csv),
the contacts' files and the coarse-grained fields (gathered in id order,
contacts_*.vtp, fields_*.vti, their .pvd), stress.csv and walls.csv
(exact sums) must be byte for byte the first folder's. In diagnostics.csv
and outlets.csv the counts (steps, contacts, particles, escapes,
discharged grains) must be equal, and every other number within 2e-14 of
the row's largest: the ledger's sums taken over subdomains in another
order (tests/domain.rs measures 4.9e-15).

usage: compare_runs.py FIRST OTHER...
"""
import csv
import sys
from pathlib import Path

TOL = 2e-14
EXACT = {"step", "time", "wall", "kind", "contacts", "particles", "escaped", "outlet", "count"}


def rows(path):
    with open(path) as f:
        return list(csv.reader(f))


def main():
    first, others = Path(sys.argv[1]), [Path(a) for a in sys.argv[2:]]
    same = sorted(
        p.relative_to(first)
        for p in first.rglob("*")
        if p.is_file()
        and (
            p.name.startswith(("state_", "particles", "frame_", "contacts", "fields"))
            or p.name in ("escapes.csv", "stress.csv", "walls.csv")
        )
    )
    assert any(str(p).startswith("state_") for p in same), f"{first}: no state files"
    for o in others:
        for p in same:
            a, b = (first / p).read_bytes(), (o / p).read_bytes()
            assert a == b, f"{o / p} differs from {first / p}"
        for name in ["diagnostics.csv", "outlets.csv"]:
            if not (first / name).exists():
                continue
            a, b = rows(first / name), rows(o / name)
            assert len(a) == len(b) and a[0] == b[0], f"{o / name}: rows or header"
            head = a[0]
            worst = 0.0
            for ra, rb in zip(a[1:], b[1:]):
                nums = [abs(float(x)) for k, x in enumerate(rb) if head[k] not in EXACT]
                scale = max(nums, default=0.0)
                for k, (x, y) in enumerate(zip(ra, rb)):
                    if head[k] in EXACT:
                        assert x == y, f"{o / name} step {ra[0]}: {head[k]} {x} vs {y}"
                    else:
                        d = abs(float(x) - float(y))
                        worst = max(worst, d / scale if scale else 0.0)
                        assert d <= TOL * scale, f"{o / name} step {ra[0]}: {head[k]} {x} vs {y}"
            print(f"{o}: {len(same)} files identical; {name} {len(a) - 1} rows, numbers within {worst:.1e} of the row's largest")


if __name__ == "__main__":
    main()
