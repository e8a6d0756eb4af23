# A training config: only the `diversity:` key is read by `qsd score`.
lambda0: 0.5
diversity:
  measure: dpp
  kernel: { kind: laplacian, norm: l1, bandwidth: 2.0 }
  weights:
    torque: 2.0
