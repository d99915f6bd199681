"""clamp_plant: Knee-lever clamp plant: kinematics, dynamics, clamping, actuators, effects, reduced model."""
