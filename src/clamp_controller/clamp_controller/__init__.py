"""clamp_controller: Velocity PID + model-based feed-forward + velocity estimators + safety supervision."""
