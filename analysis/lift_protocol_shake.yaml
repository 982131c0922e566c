# A harder lift protocol for analysis/lift_experiment.py (a LiftConfig; fields not given keep
# their defaults): the lift accelerates at 0.5 g instead of 0.05 g (the grip must carry 1.5 m g
# during the speed-up), and both grippers then shake the object for 1 s (2 cm at 2 Hz, a peak
# acceleration of 3.2 m/s^2).
lift_acceleration: 4.905
lift_speed: 0.5
shake:
  amplitude: 0.02
  frequency: 2.0
  duration: 1.0
