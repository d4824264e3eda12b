"""Tracking: constant-acceleration Kalman filter, association, track management."""

from tubeavoid.tracking.association import (
    Association,
    associate,
    classify_cl,
    trajectory_samples,
)
from tubeavoid.tracking.kalman import (
    ca_measurement_matrix,
    ca_process_noise,
    ca_transition,
    initial_state,
    measurement_noise,
    predict,
    predict_positions,
    update,
)
from tubeavoid.tracking.manager import TrackManager
from tubeavoid.tracking.structure import StructureMotion

__all__ = [
    "Association",
    "StructureMotion",
    "TrackManager",
    "associate",
    "ca_measurement_matrix",
    "ca_process_noise",
    "ca_transition",
    "classify_cl",
    "initial_state",
    "measurement_noise",
    "predict",
    "predict_positions",
    "trajectory_samples",
    "update",
]
