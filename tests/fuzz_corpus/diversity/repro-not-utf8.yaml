measure: mean_pairwise
weights: { a: ÿ }
