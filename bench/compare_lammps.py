#!/usr/bin/env python3
"""Side-by-side speed of areia and LAMMPS on the peers' S1 deck (the report's
block drop), run alternately A B A B ... on the same machine.

Usage:
  python3 bench/compare_lammps.py --N 10000 --steps 2000 --pairs 3 --threads 1 --np 1
  python3 bench/compare_lammps.py --N 10000 --steps 2000 --pairs 3 --side-by-side

--side-by-side runs the two codes at the same time instead, one thread and
one process, each on its own core: areia is run again and again while one
LAMMPS run lasts, and its median over the runs that ended before LAMMPS
did is divided by LAMMPS's throughput. A change in the shared machine's
speed then hits both codes at once (each also shares the cache and memory
path with the other, as two processes of one job would).

Each code's own loop timer is used, excluding start-up: LAMMPS's
`Loop time of T on P procs for S steps with A atoms`, areia's `wall time`
(the step loop only). Throughput = mobile particles x steps / T. Needs
`lmp` (Debian package lammps) on PATH and areia built with
`cargo build --release`. The areia scenario is scenarios/s1_block2d.toml
with the deck's geometry for N: 500 -> 25 x 20, 100000 -> 400 x 250, a
perfect square -> sqrt(N) x sqrt(N); box L = (nx + 2m) d, m = ceil(nx/8).
"""
import argparse, math, os, re, statistics, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PEERS = os.path.join(os.path.dirname(ROOT), "shared", "peers")


def lattice(n):
    nx = {500: 25, 100000: 400}.get(n, int(round(math.sqrt(n))))
    return nx, n // nx


def scenario(n, steps):
    nx, ny = lattice(n)
    m = math.ceil(nx / 8)
    d = 0.01
    L = (nx + 2 * m) * d
    text = open(os.path.join(ROOT, "scenarios", "s1_block2d.toml")).read()
    text = text.replace("max = [0.33, 0.33]", f"max = [{L!r}, {L!r}]")
    text = text.replace("origin = [0.04, 0.01]", f"origin = [{m * d!r}, 0.01]")
    text = text.replace("counts = [25, 20]", f"counts = [{nx}, {ny}]")
    text = text.replace("steps = 30000", f"steps = {steps}")
    text = text.replace("every = 100", "every = 1000")
    # no pictures in a timing run (LAMMPS draws none)
    text = re.sub(r"^(frames|frames_every|video)\s*=.*$", "", text, flags=re.M)
    return text, nx * ny


def run_areia(path, threads, work):
    exe = os.path.join(ROOT, "target", "release", "areia")
    out = subprocess.run([exe, "run", path, "--out", os.path.join(work, "areia-out"), "-q", "--force", "--threads", str(threads)],
                         capture_output=True, text=True, check=True).stdout
    t = float(re.search(r"wall time\s+([0-9.eE+-]+) s", out).group(1))
    steps = int(re.search(r"steps\s+(\d+)", out).group(1))
    n = int(re.search(r"particles\s+(\d+) mobile", out).group(1))
    return n * steps / t


def lammps_cmd(n, steps, np_):
    cmd = ["lmp", "-in", os.path.join(PEERS, "lammps", "s1_block2d.in"), "-log", "none",
           "-var", "N", str(n), "-var", "steps", str(steps)]
    if np_ > 1:
        cmd = ["mpirun", "--allow-run-as-root", "--bind-to", "none", "-np", str(np_)] + cmd
    return cmd


def lammps_rate(out):
    m = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out)[-1]
    t, _, s, a = float(m[0]), int(m[1]), int(m[2]), int(m[3])
    return a * s / t


def run_lammps(n, steps, np_, work):
    out = subprocess.run(lammps_cmd(n, steps, np_), capture_output=True, text=True, check=True, cwd=work).stdout
    return lammps_rate(out)


def side_by_side(path, n, steps, work):
    """areia (1 thread) again and again while one LAMMPS run (1 process) lasts."""
    lmp = subprocess.Popen(lammps_cmd(n, steps, 1), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                           text=True, cwd=work)
    rates = []
    while True:
        r = run_areia(path, 1, work)
        if lmp.poll() is not None:
            break
        rates.append(r)
    out = lmp.communicate()[0]
    if lmp.returncode != 0:
        raise subprocess.CalledProcessError(lmp.returncode, "lmp")
    if not rates:
        raise SystemExit("LAMMPS ended before one areia run did: use more steps")
    return statistics.median(rates), len(rates), lammps_rate(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--N", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="areia threads")
    ap.add_argument("--np", type=int, default=1, help="LAMMPS MPI processes")
    ap.add_argument("--side-by-side", action="store_true",
                    help="run the codes at the same time, 1 thread and 1 process (see above)")
    ap.add_argument("--write-scenario", metavar="PATH",
                    help="only write areia's S1 scenario at --N and --steps to PATH (no runs)")
    a = ap.parse_args()
    if a.write_scenario:
        text, n = scenario(a.N, a.steps)
        open(a.write_scenario, "w").write(text)
        print(f"wrote {a.write_scenario}: S1, {n} particles, {a.steps} steps")
        return 0
    work = tempfile.mkdtemp(prefix="areia-vs-lammps-")
    text, n = scenario(a.N, a.steps)
    path = os.path.join(work, "s1.toml")
    open(path, "w").write(text)
    if a.side_by_side:
        print(f"S1, N = {n}, {a.steps} steps; side by side: areia 1 thread, LAMMPS 1 process; Mparticle-steps/s")
        print(f"{'pair':>4} {'areia':>10} {'runs':>5} {'LAMMPS':>10} {'ratio':>8}")
        ratios, ra, rl = [], [], []
        for k in range(a.pairs):
            x, runs, y = side_by_side(path, a.N, a.steps, work)
            x, y = x / 1e6, y / 1e6
            ra.append(x); rl.append(y); ratios.append(x / y)
            print(f"{k + 1:>4} {x:>10.2f} {runs:>5} {y:>10.2f} {x / y:>8.2f}", flush=True)
        print(f"{'med':>4} {statistics.median(ra):>10.2f} {'':>5} {statistics.median(rl):>10.2f} "
              f"{statistics.median(ratios):>8.2f}")
        return 0
    print(f"S1, N = {n}, {a.steps} steps; areia {a.threads} thread(s), LAMMPS {a.np} process(es); Mparticle-steps/s")
    print(f"{'pair':>4} {'areia':>10} {'LAMMPS':>10} {'ratio':>8}")
    ratios, ra, rl = [], [], []
    for k in range(a.pairs):
        x = run_areia(path, a.threads, work) / 1e6
        y = run_lammps(a.N, a.steps, a.np, work) / 1e6
        ra.append(x); rl.append(y); ratios.append(x / y)
        print(f"{k + 1:>4} {x:>10.2f} {y:>10.2f} {x / y:>8.2f}", flush=True)
    print(f"{'med':>4} {statistics.median(ra):>10.2f} {statistics.median(rl):>10.2f} {statistics.median(ratios):>8.2f}")


if __name__ == "__main__":
    sys.exit(main())
