# Scene 'membrane': an inflatable membrane with jamming fibers on both faces, a 0 deg and a
# 90 deg set on each (Movie S5, Note S4, Fig 6). Channels: top/f0 (0 deg), top/f1 (90 deg),
# bottom/f0, bottom/f1; chamber 'membrane'. Targets: shape class flat | cylinder | dome | saddle
# (zero, zero, positive, negative Gaussian curvature) and a curvature magnitude (1/m).
/**:
  ros__parameters:
    scene: membrane
    components: [membrane]
    frame_id: jam_base
    membrane:
      radius: 0.05                 # m, sampled disc for display
      thickness: 0.002             # m, total bilayer thickness h
      stretch_per_pressure: 2.0e-06   # 1/Pa: layer stretch = 1 + c P, 1.02 at 10 kPa (documented choice)
      samples: 15
    pressure_max: 15000.0          # Pa gauge
    nominal_pressure: 10000.0      # Pa gauge, used when a shape target gives no magnitude
    vacuum_pressure: -10000.0      # Pa gauge
    jam_threshold: 5000.0          # Pa
