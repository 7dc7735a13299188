"""Live tracking: each trained model's epochs and the tasks' results, sent to TensorBoard, Weights &
Biases or MLflow while a run goes on (``RunConfig.log``, ``--log KIND[:WHERE]``)."""

from mosaic.tracking.live import LiveTracking, check_log, live_tracking, parse_log

__all__ = ["LiveTracking", "check_log", "live_tracking", "parse_log"]
