# The paper's rig: a UR3 holding the object in its two-finger gripper, in front of a RealSense
# D435i on a fixed mount. See docs/hardware.md for wiring, safety and calibration.
#
#   1. gautoao calibrate configs/ur3_d435i.yaml --out configs/calibration.json   (once per camera mount)
#   2. gautoao capture configs/ur3_d435i.yaml --out scans/sunflowers -o capture.arm.dry_run=true
#      (prints every planned motion, moves nothing), then the same without dry_run
#   3. gautoao run configs/ur3_d435i.yaml -o capture.input=scans/sunflowers -o "stages=[preprocess,reconstruct,query]"
#
# Start every scan from a pose where the object is centred in the image and the wrist can turn
# -150..+150 degrees without the gripper or cable hitting anything.
name: ur3_d435i
seed: 0
stages: [capture, preprocess, reconstruct, query]
capture:
  camera:
    plugin: realsense
    serial: ""               # set it when more than one camera is attached (the error lists them)
    width: 640
    height: 480
    fps: 30
    visual_preset: high_accuracy
    spatial_filter: true
    temporal_filter: false   # kept frames are different poses: no smoothing across them
    hole_filling: null
    warmup_frames: 30
  arm:
    plugin: ur_rtde
    host: 192.168.1.10       # the controller's IP (pendant: Settings > System > Network)
    model: ur3
    dry_run: false
    max_speed: 0.35          # rad/s: every moveJ is clamped to this
    max_acceleration: 0.6    # rad/s^2
    # UR3 joints turn +-360 deg; the limits keep the wrist cable from winding up.
    joint_lower_deg: [-360, -360, -360, -360, -360, -200]
    joint_upper_deg: [360, 360, 360, 360, 360, 200]
    max_step_deg: 160        # the first move turns the wrist to -150 deg; later poses are 13 deg apart
    # TCP box in the base frame (metres); measure it for your table and camera mount.
    workspace_min: [-0.45, -0.45, 0.05]
    workspace_max: [0.45, 0.45, 0.55]
    stale_s: 0.5
  T_W_C_file: calibration.json   # written by `gautoao calibrate`, relative to this file
  trajectory:
    wrist_start_deg: -150.0
    wrist_stop_deg: 150.0
    steps: 24
    tilt_joint: 4
    tilt_deg: [0.0, 20.0]
    relative: true
  loop:
    speed: 0.3
    acceleration: 0.5
    settle_s: 0.3            # the object swings a little after the wrist stops
    steady_tol_rad: 0.0005
    steady_timeout_s: 10.0
    poll_s: 0.02
    frames_per_pose: 3
    frame_timeout_s: 2.0
    retries: 2
# Models from the local Hugging Face cache (offline); fetch them once with `hf download <id>`
# (docs/models.md). The ONNX plugins (sam-onnx, clip-onnx, dino-onnx) read files that
# `gautoao export-onnx hf-sam|hf-clip|hf-dino` writes from the same checkpoints.
preprocess:
  segmenter: {plugin: hf-sam, model: facebook/sam-vit-base}
  clip: {plugin: hf-clip, model: openai/clip-vit-base-patch16}
  dino: {plugin: hf-dino, model: facebook/dinov2-small}
reconstruct:
  splatter: {plugin: gsplat}
query:
  part_selectors:
    - {plugin: expert}
  tasks:
    - {task: enjoy it}
    - {task: put it into the vase}
