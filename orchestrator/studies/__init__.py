"""Studies built on many runs: the sweep runner (sweep.py, variants.py), the stability maps
(stability_dda.py, coupling_map.py, window_study.py) and the paper's report (paper.py)."""
