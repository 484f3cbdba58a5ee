# The paper's numbers for +protocol=robustness_perturbation (format: bookrl/analysis/paper.py).
source: paper Fig. 4 (right)
matched_on: perturbation_scale
points:                      # percent, as printed; the paper's text gives no value at 0.5 x
  - {x: 0.0, residual: "96.37"}
  - {x: 1.0, residual: "91.37"}
  - {x: 1.5, residual: "87.17"}
