"""Reads an areia output folder's contact network (contacts.pvd and its
datasets) with the VTK library and prints what it found as JSON: the
.pvd's files, and for the last dataset the line count, each line's two
points and every cell array."""
import json, os, sys
import xml.etree.ElementTree as ET
import vtk
from vtk.util.numpy_support import vtk_to_numpy

d = sys.argv[1]
root = ET.parse(os.path.join(d, "contacts.pvd")).getroot()
files = [e.get("file") for e in root.iter("DataSet")]
r = vtk.vtkXMLPolyDataReader()
r.SetFileName(os.path.join(d, files[-1]))
r.Update()
pd = r.GetOutput()
out = {"files": files, "lines": pd.GetNumberOfLines(), "cells": pd.GetNumberOfCells()}
pts = vtk_to_numpy(pd.GetPoints().GetData()).tolist() if pd.GetNumberOfPoints() else []
ends = []
ids = vtk.vtkIdList()
lines = pd.GetLines()
lines.InitTraversal()
while lines.GetNextCell(ids):
    ends.append([pts[ids.GetId(0)], pts[ids.GetId(1)]])
out["ends"] = ends
cd = pd.GetCellData()
for name in ["force", "normal_force", "tangential_force", "overlap", "point", "id_a", "id_b"]:
    out[name] = vtk_to_numpy(cd.GetArray(name)).tolist()
print(json.dumps(out))
