"""A trained policy for deployment (python -m bookrl.export): checkpoint -> TorchScript policy + its metadata.

frozen.py    the checkpoint's normaliser and actor mean head as one TorchScript-able module, and the
             in-sim path it must match
meta.py      policy_meta.json: what a runtime needs around the network (bookrl.runtime reads it)
out_dir.py   where it goes: a new or empty folder, no shipped export, both files renamed into place together
export.py    the export itself: load, check, freeze, script, compare, describe, write
"""
