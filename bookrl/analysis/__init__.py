"""Evaluation statistics, figures and log loading for bookrl results; the paper's numbers and the
protocol and controller names they are shown with."""
