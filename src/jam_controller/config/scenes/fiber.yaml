# Scene 'fiber': one jamming fiber (70% N8, Table S2) on a vacuum channel (Movie S1, Fig 2A).
# Target: a stiffness (N/m) -> the vacuum level that gives it. No actuator, no kinematics.
/**:
  ros__parameters:
    scene: fiber
    components: [fiber]
    frame_id: jam_base
    fibers: [fiber0]
    fiber_model:            # Note S2, Table S2, SI
      E: 82000.0            # Pa
      nu: 0.5
      L: 0.12               # m
      t0: 0.001             # m
      A_c: 1.0e-06          # m^2
      A_m: 2.5e-05          # m^2
      A_pp: 4.8e-05         # m^2
      A_ps: 4.8e-05         # m^2
      A_pm: 7.2e-05         # m^2
      alpha: 0.15
      e: 0.1
      mu: 1.52
      n_fibrils: 8
      gamma: 0.7
    vacuum_pressure: -40000.0   # Pa gauge, the strongest level a stiffness target may use (Fig 2A: 0..-40 kPa)
    jam_threshold: 500.0        # Pa: a graded vacuum counts as jammed from 0.5 kPa on
