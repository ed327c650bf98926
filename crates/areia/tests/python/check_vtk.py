"""Reads an areia output folder's ParaView files with the VTK library and
prints what it found as JSON: the .pvd's datasets and times, and for the
last dataset the point count and every array; the walls file's cell count."""
import json, os, sys
import xml.etree.ElementTree as ET
import vtk
from vtk.util.numpy_support import vtk_to_numpy

d = sys.argv[1]
root = ET.parse(os.path.join(d, "particles.pvd")).getroot()
sets = [(float(e.get("timestep")), e.get("file")) for e in root.iter("DataSet")]
out = {"times": [t for t, _ in sets], "files": [f for _, f in sets]}
counts = []
for _, f in sets:
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(os.path.join(d, f))
    r.Update()
    counts.append(r.GetOutput().GetNumberOfPoints())
out["counts"] = counts
r = vtk.vtkXMLPolyDataReader()
r.SetFileName(os.path.join(d, sets[-1][1]))
r.Update()
pd = r.GetOutput()
out["n"] = pd.GetNumberOfPoints()
out["verts"] = pd.GetNumberOfVerts()
out["points"] = vtk_to_numpy(pd.GetPoints().GetData()).tolist()
for name in ["radius", "velocity", "force", "id", "type", "frozen"]:
    out[name] = vtk_to_numpy(pd.GetPointData().GetArray(name)).tolist()
w = vtk.vtkXMLPolyDataReader()
w.SetFileName(os.path.join(d, "walls.vtp"))
w.Update()
out["wall_cells"] = w.GetOutput().GetNumberOfCells()
print(json.dumps(out))
