# The paper's numbers for +protocol=deployment_matched (format: bookrl/analysis/paper.py).
source: paper Sec. V
matched_on: clearance_mm
points:                      # percent, as printed; "M ± S" = mean ± sample SD over the paper's 3 seeds
  - {x: 3.84, nominal: "37.89", residual: "98.50 ± 0.23"}
