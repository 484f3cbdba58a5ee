# The paper's numbers for +protocol=controller_comparison (format: bookrl/analysis/paper.py).
source: paper Fig. 3b
matched_on: clearance_mm     # a summary matches the point whose x is its clearance_mm
points:                      # percent, as printed; "M ± S" = mean ± sample SD over the paper's 3 seeds
  - {x: 3.0, nominal: "27.10", ppo_only: "0", residual: "93.28 ± 2.25"}
