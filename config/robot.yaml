# LittleDog robot facts shared by all nodes (not a node's parameters).
robot:
  # Nominal standing posture, contract joint order (lf, lh, rf, rh; roll, pitch, knee).
  # Body 0.16 m above flat ground, each foot under its hip-pitch joint (solved by IK
  # on urdf/littledog.urdf; test_model.py checks it).
  nominal_height: 0.16
  nominal_joints: [0.0, 0.6685, -1.4051,
                   0.0, -0.6685, 1.4051,
                   0.0, 0.6685, -1.4051,
                   0.0, -0.6685, 1.4051]
  foot_radius: 0.0103
