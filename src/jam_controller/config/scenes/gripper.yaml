# Scene 'gripper': three omnidirectional fingers (one 8-fiber segment each) on a flat palm
# (Movie S3). The palm is the scene base frame's xy-plane, its axis is z; every finger hangs
# down from the palm rim (radius 40 mm) at 0, 120 and 240 deg, its x axis pointing outward.
# Grasp modes: pinch (every fingertip toward the palm axis), hook (outward), twist (all bend
# the same way around the axis).
/**:
  ros__parameters:
    scene: gripper
    components: [actuator]
    frame_id: jam_base
    segments: [seg0, seg1, seg2]
    chains: [finger0, finger1, finger2]
    finger0:
      segments: [seg0]
      base_xyz: [0.04, 0.0, 0.0]   # m, on the palm rim
      base_rpy: [3.141592653589793, 0.0, 0.0]   # rad: finger z points down, finger x radially outward
    finger1:
      segments: [seg1]
      base_xyz: [-0.01999999999999999, 0.034641016151377546, 0.0]   # m, on the palm rim
      base_rpy: [3.141592653589793, 0.0, 2.0943951023931953]   # rad: finger z points down, finger x radially outward
    finger2:
      segments: [seg2]
      base_xyz: [-0.020000000000000018, -0.03464101615137754, 0.0]   # m, on the palm rim
      base_rpy: [3.141592653589793, 0.0, 4.1887902047863905]   # rad: finger z points down, finger x radially outward
    seg0:
      fiber_count: 8
      fiber_angles: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]   # rad, fiber j = seg0/f<j>
      length: 0.12
      inner_radius: 0.0113
      wall_thickness: 0.0012
      fiber_radius: 0.0125
    seg1:
      fiber_count: 8
      fiber_angles: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]   # rad, fiber j = seg1/f<j>
      length: 0.12
      inner_radius: 0.0113
      wall_thickness: 0.0012
      fiber_radius: 0.0125
    seg2:
      fiber_count: 8
      fiber_angles: [0.0, 0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 3.9269908169872414, 4.71238898038469, 5.497787143782138]   # rad, fiber j = seg2/f<j>
      length: 0.12
      inner_radius: 0.0113
      wall_thickness: 0.0012
      fiber_radius: 0.0125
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
