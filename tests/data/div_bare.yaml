# A bare measure mapping, no weights.
measure: mean_pairwise
