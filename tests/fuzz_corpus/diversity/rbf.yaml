measure: dpp
kernel: { kind: rbf, bandwidth: 0.5 }
