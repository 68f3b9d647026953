# `gautoao demo`: the paper's scene in the simulated world, no robot, camera, GPU or weights.
# A UR3-like sim arm turns a bouquet of sunflowers in front of a D435i-like sim camera
# (24 wrist angles at two tilts of wrist 2 = 48 frames at 320x240), then every stage listed
# in `stages` runs. Pick another object with `gautoao demo --object mug` (or
# -o capture.camera.object=mug): sunflowers, mug, hammer, knife, screwdriver, spray_bottle, and the
# hard cases padlock, flashlight, pen, jar, radio, probe (plugins/sim/README.md).
# This file is shipped inside the package (gautoao_core/presets/demo.yaml); configs/demo.yaml
# is the same file for users to copy and edit.
name: demo
seed: 0
stages: [capture, preprocess, reconstruct, query]
capture:
  camera:
    plugin: sim
    world: demo
    object: sunflowers
    width: 320
    height: 240
    seed: 0
  arm:
    plugin: sim
    world: demo
    seed: 0
  trajectory:
    wrist_start_deg: -150.0
    wrist_stop_deg: 150.0
    steps: 24
    tilt_joint: 4
    tilt_deg: [0.0, 25.0]
  loop:
    # The sim arm is still the moment a motion returns and each read renders a new frame:
    # no settling wait, one frame per pose.
    settle_s: 0.0
    poll_s: 0.0
    frames_per_pose: 1
preprocess:
  segmenter: {plugin: sim-sam}
  clip: {plugin: sim-clip}
  dino: {plugin: sim-dino}
query:
  tasks:
    - {task: enjoy it}
    - {task: put it into the vase}
