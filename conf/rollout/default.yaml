# Rollout videos and matched key frames (python -m bookrl.rollout; composed automatically).
ids: [0]               # rows (condition ids) of eval.bank to render, one video each
format: mp4            # mp4 (imageio + ffmpeg, H.264) | gif
every: 2               # one frame every N control steps (video plays in real time: fps = control_hz / every)
width: 320             # frame size in pixels (mp4: padded to even numbers for H.264)
height: 240
side_by_side: false    # nominal and the checkpoint's controller from the same condition in one video
keyframes: false       # matched key frames of nominal and the checkpoint's controller (figures.qualitative_sequence)
num_keyframes: 5       # key frames per row, at common times from the start to the longer episode's end
overlay: true          # text: controller, time, phase, insertion depth; outcome on the last frame
ghost: true            # outline of the seated target book (visual only: no collision, no effect on physics)
hold_s: 1.0            # the last frame (with the outcome) is held this long
camera:                # shelf-side camera (bookrl/sim/camera.py render)
  distance: 0.75
  yaw: -60.0
  pitch: -25.0
