#!/usr/bin/env python3
"""Speed of areia against LAMMPS on S2 (the frictional Silbert chute) and
against LIGGGHTS on S3 (the settled Hertz-Mindlin bed), from the same
initial state, run alternately A B A B ... on the same machine.

Usage:
  python3 bench/compare_peers.py s2 --nx 40 --ny 20 --nz 40 --steps 1000 --pairs 3 --threads 1 --np 1
  python3 bench/compare_peers.py s2 --nx 80 --ny 80 --nz 40 --steps 150 --pairs 3 --threads 2 --np 2
  python3 bench/compare_peers.py s3 --N 10000 --steps 1000 --pairs 3 --threads 1 --np 1
  python3 bench/compare_peers.py s2 --trace     # KE and rotational KE side by side, 1000 steps
  python3 bench/compare_peers.py drum --length 0.06 --warm 20000 --steps 500 --pairs 3 --threads 1 --np 1

S2: LAMMPS runs shared/peers/lammps/s2_chute3d.in with no warm-up and
writes its initial state (lattice, ids, the deck's sin(id) velocities);
areia reads that state (a CSV source) with the deck's physics (Hooke
k_n = 2e5, gamma_n = 50, k_t = 2/7 k_n with history, mu = 0.5, periodic
x and y, gravity tilted by 26 degrees). S3: LIGGGHTS pours and settles
N spheres with shared/peers/liggghts/s3_hertz_bed.in (settle = 1), writes
the settled bed, and both codes time `steps` steps of that bed (areia
reads it without its contact history, which builds up again within a few
steps; the peers' own timing is of the bed read from the restart).

drum: a 3D rotating drum (radius 0.1 m, axis along x, `--length` long,
3 rad/s) half filled with spheres of d = 2 mm on a simple cubic lattice
(a = 2.05 mm; --length 0.06 gives about 10^5): LAMMPS builds the fill
(create_atoms in the lower half of the drum), turns the drum for `--warm`
steps (the bed collapses and flows) and writes it; both codes time
`--steps` steps from it (areia without the contact history); Hooke with history (k_n = 2e3, gamma_n = 50, mu = 0.5),
the drum a rotating cylinder region (`fix wall/gran/region` with `rotate`
in LAMMPS, a spinning cylinder wall in areia), flat ends at rest.

Each code's own loop timer is used: LAMMPS's and LIGGGHTS's `Loop time of
T on P procs for S steps`, areia's `wall time` (the step loop only).
Throughput = mobile particles x steps / T. Needs `lmp` and `liggghts`
(Debian packages lammps, liggghts) on PATH and areia built with
`cargo build --release`.

On a shared virtual machine the hypervisor lends our CPUs to other guests
now and then (the `steal` column of /proc/stat): a run that lost CPU time
that way is slower for no reason of its own, by 10-50 % on two threads.
Each pair prints the share of CPU time stolen during each run, and the
median ratio is also given over the clean pairs (at most --max-steal
percent stolen in both runs; pairs are run again, up to twice as many as
asked, until enough are clean).
"""
import argparse, math, os, re, shutil, statistics, subprocess, sys, tempfile, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PEERS = os.path.join(os.path.dirname(ROOT), "shared", "peers")
EXE = os.path.join(ROOT, "target", "release", "areia")
FMT17 = '"%d %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g"'


def loop_time(out):
    m = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out)
    if not m:
        sys.exit("no Loop time line in the peer's output:\n" + out[-2000:])
    return float(m[-1][0]), int(m[-1][2])


def mpirun(np_):
    return [] if np_ == 1 else ["mpirun", "--allow-run-as-root", "--bind-to", "none", "-np", str(np_)]


def run_areia(path, threads, work):
    out = subprocess.run([EXE, "run", path, "--out", os.path.join(work, "areia-out"), "-q", "--force",
                          "--threads", str(threads)], capture_output=True, text=True, check=True).stdout
    t = float(re.search(r"wall time\s+([0-9.eE+-]+) s", out).group(1))
    steps = int(re.search(r"steps\s+(\d+)", out).group(1))
    n = int(re.search(r"particles\s+(\d+) mobile", out).group(1))
    return n * steps / t, os.path.join(work, "areia-out")


# ------------------------------------------------------------------ S2

def s2_deck(work, args, dump):
    deck = open(os.path.join(PEERS, "lammps", "s2_chute3d.in")).read()
    if dump:
        deck = deck.replace("run             ${wsteps}",
                            f"write_dump      all custom {work}/init.dump id type x y z vx vy vz radius mass "
                            f"modify format float %.17g\nrun             ${{wsteps}}")
    deck = deck.replace("thermo_modify   norm no", "thermo_modify   norm no format float %.17g")
    path = os.path.join(work, "s2.in")
    open(path, "w").write(deck)
    return ["lmp", "-in", path, "-log", "none", "-var", "nx", str(args.nx), "-var", "ny", str(args.ny),
            "-var", "nz", str(args.nz), "-var", "wsteps", "0", "-var", "steps", str(args.steps),
            "-var", "thev", "100"]


def s2_areia(work, args):
    lines = open(os.path.join(work, "init.dump")).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    rows = sorted((l.split() for l in lines[i + 1:] if l.strip()), key=lambda r: int(r[0]))
    with open(os.path.join(work, "s2_init.csv"), "w") as f:
        f.write("x,y,z,vx,vy,vz,radius,mass,type,frozen\n")
        for r in rows:
            f.write(",".join(r[2:10]) + f",{int(r[1]) - 1},{1 if r[1] == '2' else 0}\n")
    th = math.radians(154.0)
    text = f"""dimension = 3
[box]
min = [0.0, 0.0, -0.5]
max = [{args.nx}.0, {args.ny}.0, {args.nz + 20}.0]
periodic = ["x", "y"]
[time]
dt = 1e-4
steps = {args.steps}
[search]
skin = 0.1
[contact.particle]
law = "linear"
k_r = 2e5
gamma_n = 50.0
friction = 0.5
[body_forces]
gravity = [{math.sin(th)!r}, 0.0, {math.cos(th)!r}]
[[particles]]
source = "csv"
file = "s2_init.csv"
overlap_tolerance = 1e-6
[output]
every = 100
"""
    path = os.path.join(work, "s2.toml")
    open(path, "w").write(text)
    return path


def s2(args, work):
    out = subprocess.run(s2_deck(work, args, True), capture_output=True, text=True, check=True).stdout
    sc = s2_areia(work, args)
    if args.trace:
        lam = [l.split() for l in out.split("\n") if re.match(r"^\s+\d+\s+\d+\s", l)]
        _, adir = run_areia(sc, 1, work)
        rows = open(os.path.join(adir, "diagnostics.csv")).read().strip().split("\n")[1:]
        print("step  KE LAMMPS              KE areia                rel       rot LAMMPS            rot areia             rel")
        for l, a in zip(lam, rows):
            a = a.split(",")
            ke, rot, ka, ra = float(l[2]), float(l[3]), float(a[2]), float(a[12])
            print(f"{l[0]:>5} {ke:.16e} {ka:.16e} {abs(ka - ke) / ke:.1e}  {rot:.15e} {ra:.15e} "
                  f"{(abs(ra - rot) / rot if rot else 0):.1e}")
        return
    deck = s2_deck(work, args, False)
    pairs(lambda: run_areia(sc, args.threads, work)[0],
          lambda: peer(mpirun(args.np) + deck, args.nx * args.ny * args.nz), args.pairs,
          f"S2 {args.nx}x{args.ny}x{args.nz} ({args.nx * args.ny * args.nz} flowing), {args.steps} steps",
          f"areia {args.threads} thread(s)", f"LAMMPS {args.np} process(es)")


# ------------------------------------------------------------------ S3

def s3(args, work):
    deck = os.path.join(PEERS, "liggghts", "s3_hertz_bed.in")
    rfile = os.path.join(work, "bed.restart")
    # settle with the deck (LIGGGHTS's pour), then write the bed as text
    d = open(deck).read().replace("write_restart   ${rfile}",
                                  f"write_dump all custom {work}/bed.dump id type x y z vx vy vz radius mass "
                                  f"modify format {FMT17}\nwrite_restart   ${{rfile}}")
    path = os.path.join(work, "s3.in")
    open(path, "w").write(d)
    subprocess.run(["liggghts", "-in", path, "-log", "none", "-var", "N", str(args.N), "-var", "settle", "1",
                    "-var", "rfile", rfile], capture_output=True, text=True, check=True)
    lines = open(os.path.join(work, "bed.dump")).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    rows = sorted((l.split() for l in lines[i + 1:] if l.strip()), key=lambda r: int(r[0]))
    with open(os.path.join(work, "bed.csv"), "w") as f:
        f.write("x,y,z,vx,vy,vz,radius,mass\n")
        for r in rows:
            f.write(",".join(r[2:10]) + "\n")
    W = 0.125 * math.sqrt(args.N / 10000)
    text = open(os.path.join(ROOT, "scenarios", "s3_hertz_bed.toml")).read()
    text = text.replace("max = [0.125, 0.125, 0.2]", f"max = [{W!r}, {W!r}, 0.2]")
    text = text.replace("steps = 10000", f"steps = {args.steps}")
    text = text[:text.index("[[particles]]")] + (
        '[[particles]]\nsource = "csv"\nfile = "bed.csv"\noverlap_tolerance = 0.05\n[output]\nevery = 100\n')
    sc = os.path.join(work, "s3.toml")
    open(sc, "w").write(text)
    bench = ["liggghts", "-in", deck, "-log", "none", "-var", "N", str(args.N), "-var", "steps", str(args.steps),
             "-var", "rfile", rfile]
    pairs(lambda: run_areia(sc, args.threads, work)[0], lambda: peer(mpirun(args.np) + bench, args.N),
          args.pairs, f"S3 settled bed, N = {args.N}, {args.steps} steps",
          f"areia {args.threads} thread(s)", f"LIGGGHTS {args.np} process(es)")


# ------------------------------------------------------------------ drum

DRUM_FILL = """units           si
atom_style      sphere
atom_modify     map array
boundary        f f f
newton          off
comm_modify     vel yes
region          box block -${hl} ${hl} -0.102 0.102 -0.102 0.102 units box
create_box      1 box
region          inner cylinder x 0 0 0.098 -${hf} ${hf} side in units box
region          low block INF INF INF INF INF -0.001 units box
region          fill intersect 2 inner low
lattice         sc 0.00205
create_atoms    1 region fill
set             type 1 diameter 0.002
set             type 1 density 2500
velocity        all set 0 0 0
"""

DRUM_PHYSICS = """pair_style      gran/hooke/history 2e3 NULL 50.0 NULL 0.5 1
pair_coeff      * *
neighbor        0.0002 bin
neigh_modify    delay 0 every 1 check yes
timestep        5e-6
fix             1 all nve/sphere
fix             2 all gravity 9.81 vector 0 0 -1
variable        theta equal 3.0*elapsed*dt
region          drum cylinder x 0 0 0.1 -${hl} ${hl} side in move NULL NULL NULL rotate v_theta 0 0 0 1 0 0 units box
fix             3 all wall/gran/region hooke/history 2e3 NULL 50.0 NULL 0.5 1 region drum
fix             4 all wall/gran hooke/history 2e3 NULL 50.0 NULL 0.5 1 xplane -${hl} ${hl}
thermo          1000
thermo_modify   norm no
"""


def drum_vars(args):
    hl = args.length / 2
    return ["-log", "none", "-var", "hl", repr(hl), "-var", "hf", repr(hl - 0.0012)]


def drum_warm(work, args):
    """The lattice fill, run `--warm` steps in the turning drum (the bed
    collapses and starts to flow), written as text and as a restart."""
    deck = (DRUM_FILL + DRUM_PHYSICS + f"run             {args.warm}\n"
            f"write_dump      all custom {work}/drum.dump id type x y z vx vy vz radius mass "
            "modify format float %.17g\n"
            f"write_restart   {work}/drum.restart\n")
    path = os.path.join(work, "drum_warm.in")
    open(path, "w").write(deck)
    subprocess.run(["lmp", "-in", path] + drum_vars(args), capture_output=True, text=True, check=True)


def drum_deck(work, args):
    """LAMMPS's timed run, from the warmed bed's restart."""
    deck = (f"read_restart    {work}/drum.restart\n" + DRUM_PHYSICS +
            f"run             {args.steps}\n")
    path = os.path.join(work, "drum.in")
    open(path, "w").write(deck)
    return ["lmp", "-in", path] + drum_vars(args)


def drum(args, work):
    drum_warm(work, args)
    lines = open(os.path.join(work, "drum.dump")).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    rows = sorted((l.split() for l in lines[i + 1:] if l.strip()), key=lambda r: int(r[0]))
    with open(os.path.join(work, "drum.csv"), "w") as f:
        f.write("x,y,z,vx,vy,vz,radius,mass\n")
        for r in rows:
            f.write(",".join(r[2:10]) + "\n")
    hl = args.length / 2
    text = f"""dimension = 3
[box]
min = [{-hl!r}, -0.102, -0.102]
max = [{hl!r}, 0.102, 0.102]
[time]
dt = 5e-6
steps = {args.steps}
[search]
skin = 0.0002
[contact.particle]
law = "linear"
k_r = 2e3
gamma_n = 50.0
friction = 0.5
[body_forces]
gravity = [0.0, 0.0, -9.81]
[[walls]]
kind = "cylinder"
point = [0.0, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
radius = 0.1
angular_velocity = 3.0
[[walls]]
kind = "box"
sides = ["x_min", "x_max"]
[[particles]]
source = "csv"
file = "drum.csv"
overlap_tolerance = 0.1
[output]
every = 100
"""
    sc = os.path.join(work, "drum.toml")
    open(sc, "w").write(text)
    n = len(rows)
    pairs(lambda: run_areia(sc, args.threads, work)[0],
          lambda: peer(mpirun(args.np) + drum_deck(work, args), n), args.pairs,
          f"3D drum, N = {n}, {args.steps} steps after {args.warm} in LAMMPS", f"areia {args.threads} thread(s)",
          f"LAMMPS {args.np} process(es)")


# ------------------------------------------------------------------ common

def peer(cmd, n):
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=tempfile.gettempdir()).stdout
    t, steps = loop_time(out)
    return n * steps / t


def steal_ticks():
    """The machine's stolen time so far (ticks of 1/100 s): the eighth
    number of /proc/stat's `cpu` line, the time the hypervisor ran other
    guests on our virtual CPUs. None where the file has no such field."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8]) if fields[0] == "cpu" and len(fields) > 8 else None
    except OSError:
        return None


def timed(run):
    """`run()` and the share of the machine's CPU time stolen meanwhile
    (stolen CPU-seconds over wall seconds x CPUs; None when unknown)."""
    s0, t0 = steal_ticks(), time.monotonic()
    value = run()
    s1, t1 = steal_ticks(), time.monotonic()
    if s0 is None or s1 is None:
        return value, None
    return value, (s1 - s0) / 100.0 / max(t1 - t0, 1e-9) / (os.cpu_count() or 1)


def pairs(a, b, n, title, na, nb):
    """`n` pairs A B, B A, ... On a shared virtual machine a run whose CPUs
    were stolen (by other guests) is slower by an amount unrelated to the
    code: each run's stolen share is printed, and the median is also given
    over the pairs where neither run lost more than --max-steal; such pairs
    are run again, up to 2n extra runs in all, until n are clean."""
    ra, rb, sa, sb = [], [], [], []
    extra, k = 0, 0
    while True:
        for first in ([a, b] if k % 2 == 0 else [b, a]):
            v, st = timed(first)
            (ra if first is a else rb).append(v)
            (sa if first is a else sb).append(st)
        k += 1
        clean = [i for i in range(k) if ok(sa[i]) and ok(sb[i])]
        if k >= n and (len(clean) >= n or extra >= 2 * n):
            break
        if k >= n:
            extra += 1
    ratios = [x / y for x, y in zip(ra, rb)]
    print(title)
    print(f"  {na}: " + " ".join(f"{x:.3e}" for x in ra) + f"  median {statistics.median(ra):.3e} particle-steps/s")
    print(f"  {nb}: " + " ".join(f"{x:.3e}" for x in rb) + f"  median {statistics.median(rb):.3e}")
    print(f"  ratio per pair: " + " ".join(f"{r:.2f}" for r in ratios) + f"  median {statistics.median(ratios):.2f}")
    if any(s is not None for s in sa + sb):
        pct = lambda s: "?" if s is None else f"{100 * s:.1f}"
        print("  CPU stolen per pair (%, A/B): " + " ".join(f"{pct(x)}/{pct(y)}" for x, y in zip(sa, sb)))
        good = [ratios[i] for i in clean]
        if good:
            print(f"  ratio over the {len(good)} pairs with at most {100 * MAX_STEAL:.1f} % stolen: "
                  + " ".join(f"{r:.2f}" for r in good) + f"  median {statistics.median(good):.2f}")
        else:
            print(f"  no pair ran with at most {100 * MAX_STEAL:.1f} % stolen")


MAX_STEAL = 0.01


def ok(s):
    return s is None or s <= MAX_STEAL


def main():
    global MAX_STEAL, EXE
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", choices=["s2", "s3", "drum"])
    ap.add_argument("--length", type=float, default=0.06, help="drum: its length along the axis (m)")
    ap.add_argument("--warm", type=int, default=20000, help="drum: LAMMPS steps before the timed runs")
    ap.add_argument("--nx", type=int, default=40)
    ap.add_argument("--ny", type=int, default=20)
    ap.add_argument("--nz", type=int, default=40)
    ap.add_argument("--N", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--trace", action="store_true", help="S2: print both energy traces instead of timing")
    ap.add_argument("--exe", default=EXE, help="the areia binary (default: this checkout's release build)")
    ap.add_argument("--max-steal", type=float, default=1.0,
                    help="percent of the CPU time stolen by other guests above which a pair is not clean")
    args = ap.parse_args()
    MAX_STEAL = args.max_steal / 100.0
    EXE = args.exe
    if not os.path.exists(EXE):
        sys.exit("build areia first: cargo build --release")
    peer, package = ("liggghts", "liggghts") if args.case == "s3" else ("lmp", "lammps")
    if shutil.which(peer) is None:
        sys.exit(f"`{peer}` is not on PATH: install it with `apt-get install {package}` (Debian/Ubuntu)")
    if args.np > 1 and shutil.which("mpirun") is None:
        sys.exit(f"--np {args.np} needs `mpirun`: install it with `apt-get install openmpi-bin`")
    with tempfile.TemporaryDirectory(prefix="areia-peers-") as work:
        {"s2": s2, "s3": s3, "drum": drum}[args.case](args, work)


if __name__ == "__main__":
    main()
