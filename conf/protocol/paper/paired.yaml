# The paper's numbers for +protocol=paired, its hardware study (format: bookrl/analysis/paper.py).
source: paper Sec. IV-D, Table IV
controller_a: nominal        # the table's A and B
controller_b: residual
table: {both_succeed: 6, both_fail: 9, a_only: 2, b_only: 13, n: 30, p_value: "0.0074"}   # exact McNemar p
rates:                       # marginal success rate per constraint level, percent, as printed
  overall: {nominal: "26.7", residual: "63.3"}
  loose: {nominal: "40", residual: "90"}
  medium: {nominal: "30", residual: "70"}
  tight: {nominal: "10", residual: "30"}
