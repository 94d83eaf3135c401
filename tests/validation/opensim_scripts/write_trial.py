"""Write a running trial the way OpenSim 4.6 writes one (run in a subprocess: opensim and
casadi cannot share a process): an inverse-kinematics ``.mot`` with every coordinate of
the model (the locked ones included) in degrees, and an ExternalLoads GRF ``.mot`` in N.

Usage: ``python write_trial.py MODEL.osim IN.json OUT_DIR``; ``IN.json`` holds ``time``
(n,), ``coordinates`` {name: (n,) [rad or m]} and ``grf`` {label: (n,) [N]}. Prints the
coordinate names of the model as JSON.
"""

import json
import sys
from pathlib import Path

import opensim as osim

model_path, data_path, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
data = json.loads(Path(data_path).read_text())
model = osim.Model(model_path)
model.initSystem()
names = [
    model.getCoordinateSet().get(i).getName() for i in range(model.getCoordinateSet().getSize())
]
time = data["time"]

# inverse kinematics: every coordinate of the model, rotations in degrees
table = osim.TimeSeriesTable()
table.setColumnLabels(names)
for k, t in enumerate(time):
    row = []
    for name in names:
        c = model.getCoordinateSet().get(name)
        v = data["coordinates"].get(name, [0.0] * len(time))[k]
        rotational = c.getMotionType() == osim.Coordinate.Rotational
        row.append(v * 180.0 / 3.141592653589793 if rotational else v)
    table.appendRow(t, osim.RowVector(row))
table.addTableMetaDataString("inDegrees", "yes")
osim.STOFileAdapter.write(table, str(out / "ik.mot"))

# ground reaction forces in N, ExternalLoads labels
grf = osim.TimeSeriesTable()
labels = list(data["grf"])
grf.setColumnLabels(labels)
for k, t in enumerate(time):
    grf.appendRow(t, osim.RowVector([data["grf"][lab][k] for lab in labels]))
grf.addTableMetaDataString("units", "N")
osim.STOFileAdapter.write(grf, str(out / "grf.mot"))
print(json.dumps(names))
