# A bare measure mapping.
measure: mean_pairwise
norm: l2
weights: { torque: 2.0 }
