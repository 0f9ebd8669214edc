"""References of higher order than the fluid models they judge (issue 11, phase 1).

- `conformal`: a fully nonlinear potential-flow solver in conformal variables (finite depth,
  periodic, pseudo-spectral): the exact solitary wave and its reflection at a vertical wall.
- `tables`: builds the committed tables under tests/data/ with that solver.
- `data`: loads the committed tables and interpolates them (numpy in, numpy out).
"""
