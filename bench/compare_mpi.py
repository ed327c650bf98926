#!/usr/bin/env python3
"""areia on P MPI processes against areia on P threads against LAMMPS on P
processes, on S1 (the report's block drop) or S2 (the frictional Silbert
chute), run in rounds A B C, B C A, C A B ... on the same machine.

Usage:
  python3 bench/compare_mpi.py s1 --N 100000 --steps 2000 --rounds 3
  python3 bench/compare_mpi.py s1 --N 1000000 --steps 200 --rounds 2
  python3 bench/compare_mpi.py s2 --nx 80 --ny 80 --nz 40 --steps 150 --rounds 2

Needs `lmp` (Debian lammps) and `mpirun` on PATH, areia built twice:
`cargo build --release` (target/release/areia, the threads) and the MPI
build in its own folder,
`CARGO_TARGET_DIR=target/mpi cargo build --release -p areia-cli --features mpi`
(target/mpi/release/areia, or --mpi-exe). The decks and scenarios are
bench/compare_lammps.py's (S1) and bench/compare_peers.py's (S2, from
LAMMPS's own initial state). Each process of the MPI run has one thread
(`--threads 1`), as each LAMMPS process has; all runs use `mpirun
--bind-to none`. Each code's own loop timer: LAMMPS's `Loop time`,
areia's `wall time` (the step loop, exchanges and collectives
included). Throughput = mobile particles x steps / T; ratios are taken
within each round.
"""
import argparse, os, re, statistics, subprocess, sys, tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import compare_lammps  # noqa: E402
import compare_peers  # noqa: E402

ROOT = compare_peers.ROOT
EXE = os.path.join(ROOT, "target", "release", "areia")


def areia(cmd, path, work, threads):
    out = subprocess.run(cmd + ["run", path, "--out", os.path.join(work, "areia-out"), "-q", "--force",
                                "--threads", str(threads)], capture_output=True, text=True, check=True).stdout
    t = float(re.search(r"wall time\s+([0-9.eE+-]+) s", out).group(1))
    steps = int(re.search(r"steps\s+(\d+)", out).group(1))
    n = int(re.search(r"particles\s+(\d+) mobile", out).group(1))
    return n * steps / t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=["s1", "s2"])
    ap.add_argument("--N", type=int, default=100000, help="S1 particles")
    ap.add_argument("--nx", type=int, default=80)
    ap.add_argument("--ny", type=int, default=80)
    ap.add_argument("--nz", type=int, default=40)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--np", type=int, default=2, help="processes and threads")
    ap.add_argument("--mpi-exe", default=os.path.join(ROOT, "target", "mpi", "release", "areia"))
    a = ap.parse_args()
    for exe in (EXE, a.mpi_exe):
        if not os.path.exists(exe):
            sys.exit(f"{exe} is missing: build areia first (see the usage above)")
    mpirun = ["mpirun", "--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-np", str(a.np)]
    work = tempfile.mkdtemp(prefix="areia-mpi-")
    if a.case == "s1":
        text, n = compare_lammps.scenario(a.N, a.steps)
        path = os.path.join(work, "s1.toml")
        open(path, "w").write(text)
        lammps = lambda: compare_lammps.run_lammps(a.N, a.steps, a.np, work)
        title = f"S1, N = {n}, {a.steps} steps"
    else:
        a.trace = False
        subprocess.run(compare_peers.s2_deck(work, a, True), capture_output=True, text=True, check=True)
        path = compare_peers.s2_areia(work, a)
        deck = compare_peers.s2_deck(work, a, False)
        n = a.nx * a.ny * a.nz
        lammps = lambda: compare_peers.peer(mpirun + deck, n)
        title = f"S2 {a.nx}x{a.ny}x{a.nz} ({n} flowing), {a.steps} steps"
    runs = {
        f"areia {a.np} processes": lambda: areia(mpirun + [a.mpi_exe], path, work, 1),
        f"areia {a.np} threads": lambda: areia([EXE], path, work, a.np),
        f"LAMMPS {a.np} processes": lammps,
    }
    names = list(runs)
    got = {k: [] for k in names}
    print(f"{title}; million particle-steps/s", flush=True)
    for r in range(a.rounds):
        order = names[r % 3:] + names[:r % 3]
        for k in order:
            got[k].append(runs[k]() / 1e6)
        print(f"round {r + 1}: " + ", ".join(f"{k} {got[k][-1]:.2f}" for k in names), flush=True)
    lam = got[names[2]]
    for k in names:
        print(f"  {k}: " + " ".join(f"{x:.2f}" for x in got[k]) + f"  median {statistics.median(got[k]):.2f}")
    for k in names[:2]:
        ratios = [x / y for x, y in zip(got[k], lam)]
        print(f"  {k} / LAMMPS per round: " + " ".join(f"{x:.2f}" for x in ratios)
              + f"  median {statistics.median(ratios):.2f}")
    ratios = [x / y for x, y in zip(got[names[0]], got[names[1]])]
    print(f"  processes / threads per round: " + " ".join(f"{x:.2f}" for x in ratios)
          + f"  median {statistics.median(ratios):.2f}")


if __name__ == "__main__":
    main()
