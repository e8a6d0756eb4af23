diversity:
  measure: mean_pairwise
  norm: linf
  weights: { "direction": 2, "row": 0 }
