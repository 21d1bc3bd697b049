"""Identification of robot models from measurements (paper Sec. 4.3).

* :mod:`~robometry.identification.kinematic` — kinematic calibration by iterative least
  squares over all parameters (joints, Hayati betas, base and tool), with the paper's
  repeated 80/20 splits for the parameter standard deviations (Table 3);
* :mod:`~robometry.identification.observability` — identifiability (rank, redundant and
  unobservable parameters by name, correlations) and observability indices O1–O5;
* :mod:`~robometry.identification.stiffness` — joint compliances from unloaded and loaded
  measurements, repeated 30/10 splits (Table 5);
* :mod:`~robometry.identification.repeatability` — joint repeatability from single-joint
  moves (Table 4);
* :mod:`~robometry.identification.data` — the input CSV schemas;
* :mod:`~robometry.identification.synthetic` — simulated data sets from the virtual robot.
"""

from robometry.identification.data import MeasurementTable, read_measurements, write_measurements
from robometry.identification.kinematic import (
    CalibrationStudy,
    ConvergenceError,
    KinematicCalibration,
    KinematicFit,
)
from robometry.identification.observability import (
    Identifiability,
    ObservabilityIndices,
    RemovedParameter,
)
from robometry.identification.repeatability import RepeatabilityResult, identify_repeatability
from robometry.identification.stiffness import (
    DeformationGroups,
    StiffnessIdentification,
    StiffnessStudy,
    deformation_groups,
)

__all__ = [
    "CalibrationStudy",
    "ConvergenceError",
    "DeformationGroups",
    "Identifiability",
    "KinematicCalibration",
    "KinematicFit",
    "MeasurementTable",
    "ObservabilityIndices",
    "RemovedParameter",
    "RepeatabilityResult",
    "StiffnessIdentification",
    "StiffnessStudy",
    "deformation_groups",
    "identify_repeatability",
    "read_measurements",
    "write_measurements",
]
