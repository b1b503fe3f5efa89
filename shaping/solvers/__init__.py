"""Problems and what judges them: the shaping NLP, the GPM refinement, on/off thrust, the inverse
polynomial, the continuous CR3BP flight; outcome codes, the graph cache, results and
verification.
"""
