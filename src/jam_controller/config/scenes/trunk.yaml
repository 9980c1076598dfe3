# Scene 'trunk': three segments in series, 8 jamming fibers each at j x 45 deg (a continuum trunk).
# A ROS 2 parameter file: every node reads the /** section (docs/scenes.md).
/**:
  ros__parameters:
    scene: trunk
    components: [actuator]
    frame_id: jam_base
    segments: [seg0, seg1, seg2]
    chains: [trunk]
    trunk:
      segments: [seg0, seg1, seg2]
      base_xyz: [0.0, 0.0, 0.0]   # m
      base_rpy: [0.0, 0.0, 0.0]   # rad
    seg0:
      fiber_count: 8
      fiber_angles: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]   # rad, fiber j = seg0/f<j>
      length: 0.12            # m, rest length L
      inner_radius: 0.0113    # m, R (eq 28)
      wall_thickness: 0.0012  # m, T (eq 28)
      fiber_radius: 0.0125    # m, r (eq 29)
    seg1:
      fiber_count: 8
      fiber_angles: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]   # rad, fiber j = seg1/f<j>
      length: 0.12            # m, rest length L
      inner_radius: 0.0113    # m, R (eq 28)
      wall_thickness: 0.0012  # m, T (eq 28)
      fiber_radius: 0.0125    # m, r (eq 29)
    seg2:
      fiber_count: 8
      fiber_angles: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]   # rad, fiber j = seg2/f<j>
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
    pressure_max: 15000.0   # Pa gauge, safe maximum chamber pressure (limit point ~32.9 kPa)
    limit_margin: 0.1       # pressure_max must stay below (1 - margin) x limit-point pressure
    nominal_pressure: 10000.0   # Pa gauge, about 90 deg of bend for one fiber
    vacuum_pressure: -10000.0   # Pa gauge, vacuum for jammed fibers (10 kPa)
    jam_threshold: 5000.0       # Pa, |sleeve pressure| above which a fiber counts as jammed
