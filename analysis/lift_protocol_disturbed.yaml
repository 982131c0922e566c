# The harder lift protocol of analysis/lift_experiment_20_objects (a LiftConfig; fields not given
# keep their defaults). The lift accelerates at 0.5 g instead of 0.05 g, so the grip carries
# 1.5 m g while it speeds up; after the 1 s hold, four 0.5 s pulses (0.1 s raised-cosine ramps)
# push the object at its centre of mass with a force of 0.5 m g along a seeded random direction
# and twist it with a torque of 0.5 m g x 0.1 m about a seeded random axis. A pair that only
# just balances gravity fails; one with a margin in every direction holds.
lift_acceleration: 4.905
lift_speed: 0.5
disturbance:
  force_fraction: 0.5
  torque_fraction: 0.5
  lever_arm: 0.1
  pulses: 4
  pulse_duration: 0.5
  ramp_duration: 0.1
