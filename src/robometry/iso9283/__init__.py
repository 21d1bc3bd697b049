"""ISO 9283:1998 performance characteristics of industrial robots.

* :mod:`~robometry.iso9283.pose` — pose characteristics (clauses 7, 9, 10) as batched
  NumPy kernels: AP, RP, vAP, AD/RD, stabilization, overshoot, drift, exchangeability,
  static compliance, plus clearly labelled non-ISO extras;
* :mod:`~robometry.iso9283.path` — path characteristics (clauses 8 and 11): AT/RT,
  cornering, path velocity, weaving;
* :mod:`~robometry.iso9283.measurement` — the tidy CSV of attained poses, validated
  (schema in docs/measurement-format.md);
* :mod:`~robometry.iso9283.registration` — tracker-to-base registration, 3-SMR poses;
* :mod:`~robometry.iso9283.evaluate` — tables in, characteristics and files out.

The submodules are imported on demand (``from robometry.iso9283.pose import
pose_accuracy``), so that importing one does not pull in pandas or matplotlib.
"""
