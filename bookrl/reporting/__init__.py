"""The evaluation report of python -m bookrl.report: summaries found under directories, one markdown document.

summaries.py   find and check the summary files (summary.json, protocol_summary.json, paired.json)
groups.py      the line of the results table a summary belongs to (Group: protocol, controller, setting)
sections.py    the document's tables: results, failure modes, physical quantities, paired study, figures
document.py    the whole document, written to its file
"""
