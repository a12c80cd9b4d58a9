"""The industry-style colour classifiers of the paper's Alg. 1 and Table I."""
