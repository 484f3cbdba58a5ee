# The paper's numbers for +protocol=robustness_clearance (format: bookrl/analysis/paper.py).
source: paper Fig. 4 (left)
matched_on: clearance_mm
points:                      # percent, as printed (the paper gives no nominal values for this sweep)
  - {x: 1.0, residual: "9.38"}
  - {x: 2.0, residual: "54.35"}
  - {x: 3.0, residual: "93.28"}
  - {x: 4.0, residual: "~98"}    # the paper's text: "approximately 98 %"
  - {x: 5.0, residual: "~98"}
