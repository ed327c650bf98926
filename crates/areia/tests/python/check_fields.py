"""Reads an areia output folder's coarse-grained fields (fields.pvd and
its image data) with the VTK library and prints what it found as JSON:
the .pvd's files, and for the last dataset its dimensions, origin,
spacing and every point array."""
import json, os, sys
import xml.etree.ElementTree as ET
import vtk
from vtk.util.numpy_support import vtk_to_numpy

d = sys.argv[1]
root = ET.parse(os.path.join(d, "fields.pvd")).getroot()
files = [e.get("file") for e in root.iter("DataSet")]
r = vtk.vtkXMLImageDataReader()
r.SetFileName(os.path.join(d, files[-1]))
r.Update()
img = r.GetOutput()
out = {
    "files": files,
    "dims": list(img.GetDimensions()),
    "origin": list(img.GetOrigin()),
    "spacing": list(img.GetSpacing()),
}
pd = img.GetPointData()
for name in ["density", "solid_fraction", "velocity", "temperature", "stress", "contact_stress", "kinetic_stress"]:
    out[name] = vtk_to_numpy(pd.GetArray(name)).ravel().tolist()
print(json.dumps(out))
