"""The paper's evaluation protocols (SPEC "Evaluation protocols"), run by python -m bookrl.protocol.

runs.py       the (controller, checkpoint) runs of a protocol and the summary of each run
bank.py       the bank protocols: every run on the frozen bank of each sweep point, aggregated over seeds
paired.py     the paired protocol: two controllers on the same matched conditions, McNemar's test
writers.py    what they write beside the results CSVs: the bank protocols' figures, the paired tables
"""
