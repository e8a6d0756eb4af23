measure: mean_pairwise
---
measure: dpp
