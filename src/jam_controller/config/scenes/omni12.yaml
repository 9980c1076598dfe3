# Scene 'omni12': the omni segment with 12 jamming fibers at j x 30 deg: the reading of Fig S8 in which
# its 24 directions are 12 single fibers and 12 adjacent pairs (the supplement gives no fiber count;
# the 'omni' scene's 8 fibers give 24 patterns but 16 directions). docs/model.md, "Fig S8".
# A ROS 2 parameter file: every node reads the /** section (docs/scenes.md).
/**:
  ros__parameters:
    scene: omni12
    components: [actuator]
    frame_id: jam_base
    segments: [seg0]
    chains: [omni12]
    omni12:
      segments: [seg0]
      base_xyz: [0.0, 0.0, 0.0]   # m
      base_rpy: [0.0, 0.0, 0.0]   # rad
    seg0:
      fiber_count: 12
      fiber_angles: [0.0, 0.5235987755982988, 1.0471975511965976, 1.5707963267948966, 2.0943951023931953, 2.6179938779914944, 3.141592653589793, 3.665191429188092, 4.1887902047863905, 4.71238898038469, 5.235987755982989, 5.759586531581287]   # rad, fiber j = seg0/f<j>
      length: 0.12            # m, rest length L
      inner_radius: 0.0113    # m, R (eq 28)
      wall_thickness: 0.0012  # m, T (eq 28)
      fiber_radius: 0.0125    # m, r (eq 29)
    # Materials and geometry: the defaults of docs/model.md (Tables S2, S3; Note S5).
    fiber_model:            # Note S2, Table S2, SI
      E: 82000.0            # Pa, Young's modulus of the silicone
      n_fibrils: 8          # N, fibrils per fiber (70% N8)
      gamma: 0.7            # polyester length fraction
    ogden:                  # Table S3; mu_p = coefficients * unit
      alphas: [1.915, 3.019]
      coefficients: [3.842, -0.3533]
      # unit: default 63.6 kPa / (0.5 sum c_p a_p) ~ 20.22 kPa (docs/model.md)
    pressure_max: 15000.0   # Pa gauge, safe maximum chamber pressure (limit point ~32.9 kPa)
    limit_margin: 0.1       # pressure_max must stay below (1 - margin) x limit-point pressure
    nominal_pressure: 10000.0   # Pa gauge, about 90 deg of bend for one fiber
    vacuum_pressure: -10000.0   # Pa gauge, vacuum for jammed fibers (10 kPa)
    jam_threshold: 5000.0       # Pa, |sleeve pressure| above which a fiber counts as jammed
