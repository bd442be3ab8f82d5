# Parameters of `ros2 run robocap_sim node --ros-args --params-file sim_params.yaml`.
robocap_sim:
  ros__parameters:
    seed: 0
    num_actions: 0          # 0 = endless
    speed_factor: 1.0       # simulated seconds per wall second
    frame_id: hand_camera_frame
    exit_when_done: true
    period_s: 0.3           # paper: observations every 0.3 s
    action_mix: [1.0, 1.0, 1.0, 1.0, 1.0]   # bring, put, pick_up, drop, go_to_see
    idle_between_actions_s: 4.0
