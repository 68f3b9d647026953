# Real images with real models: Hugging Face transformers checkpoints on an existing capture.
# No robot, camera or GPU; the cpu splatter. The models come from the local Hugging Face cache
# (offline by default); fetch them once with
#   hf download openai/clip-vit-base-patch16
#   hf download facebook/dinov2-small
#   hf download facebook/sam-vit-base
# The capture here is the APC shelf sample scene (shared/data/apc-shelf-scene-0000), converted
# with `python -m gautoao_core.datasets.apc SRC scans/apc-shelf`; it has no ground-truth labels,
# so the object and the tasks are written below and the part comes from the offline `fixed`
# selector. For your own capture set capture.input, preprocess.isolation (where the object sits
# in E) and the query section:
#   gautoao run configs/real_hf.yaml -o capture.input=scans/my_object
name: real_hf
seed: 0
stages: [preprocess, reconstruct, query]
capture:
  input: ../scans/apc-shelf     # relative to this file
preprocess:
  segmenter: {plugin: hf-sam, model: facebook/sam-vit-base}
  clip: {plugin: hf-clip, model: openai/clip-vit-base-patch16}
  dino: {plugin: hf-dino, model: facebook/dinov2-small}
  isolation:
    center_E: [1.65, 0.0, 1.11]  # the middle of the shelf bin in the scene frame (m)
    radius_m: 0.35
reconstruct:
  splatter: {plugin: cpu}
  fit:
    downscale: 2
query:
  object: the items in the shelf bin
  tasks:
    - {task: pick up the box}
  part_selectors:
    - {plugin: fixed, part: box}
