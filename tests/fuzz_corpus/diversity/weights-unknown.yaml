measure: dpp
weights: { zzz_unknown: 2, bd_0: 1, bd_1: 1, bd_2: 1, bd_3: 1, bd_4: 1, bd_5: 1, bd_6: 1, bd_7: 1, bd_8: 1, bd_9: 1, bd_10: 1, bd_11: 1, bd_12: 1, bd_13: 1, bd_14: 1, bd_15: 1, bd_16: 1, bd_17: 1, bd_18: 1, bd_19: 1 }
