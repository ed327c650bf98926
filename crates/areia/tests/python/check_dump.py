"""Reads an areia LAMMPS dump (text or .gz) with OVITO's Python module and
prints, as JSON, the frame count and the last frame's particle count,
identifiers, radii and velocities."""
import json, sys
from ovito.io import import_file

pipe = import_file(sys.argv[1])
data = pipe.compute(pipe.source.num_frames - 1)
p = data.particles
out = {
    "frames": pipe.source.num_frames,
    "n": p.count,
    "id": [int(x) for x in p.identifiers],
    "radius": [float(x) for x in p["Radius"]],
    "velocity": [[float(c) for c in v] for v in p["Velocity"]],
    "position": [[float(c) for c in v] for v in p.positions],
}
print(json.dumps(out))
