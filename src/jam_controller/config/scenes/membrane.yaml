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
      radius: 0.05                 # m, disc radius: the sampled surface and the thin-shell gain
      thickness: 0.002             # m, total bilayer thickness h
      shear_modulus: 63600.0       # Pa, mu0 = 2 (C10 + C01) of the Note S5 silicone
      # stretch_per_pressure (1/Pa) unset: the free face stretches by 1 + c P with the thin-shell
      # estimate c = radius / (6 mu0 thickness) = 6.55e-5 1/Pa (docs/model.md, "Pressure to stretch")
      samples: 15
    pressure_max: 1400.0           # Pa gauge: 0.9 x the bare sheet's limit point (1.58 kPa), c P <= 0.09
    nominal_pressure: 500.0        # Pa gauge, used when a shape target gives no magnitude (c P = 0.033)
    vacuum_pressure: -10000.0      # Pa gauge
    jam_threshold: 5000.0          # Pa
