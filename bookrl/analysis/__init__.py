"""Evaluation statistics, figures and log loading for bookrl results."""
