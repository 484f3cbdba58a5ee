"""Rollout videos and matched key frames (python -m bookrl.rollout): chosen bank rows run in rendered scenes.

recording.py   run each row once with a frame every few control steps (ghost.py: the seated book's outline)
overlay.py     the text on the frames (controller, time, phase, depth, outcome); two clips side by side
writers.py     MP4 / GIF files and the matched key-frame figure
rollout.py     the command's work: check the options, record each controller, write the files
"""
