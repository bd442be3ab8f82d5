# Parameters of the robocap graph; used by launch/robocap.launch.py, or per node with
#   ros2 run robocap_captioner node --ros-args --params-file robocap_params.yaml
robocap_segmenter:
  ros__parameters:
    model: ""                    # empty: share/robocap_captioner/models/default
    use_boundary_topic: true     # close actions on /robot/executive/action_done when published
    hold_time_s: 3.0             # else: the robot still this long ends an action
    joint_tolerance: 0.002
    twist_tolerance: 0.005
    min_action_frames: 3
    max_action_s: 180.0
    boundary_fallback_factor: 4.0
    max_frame_gap_s: 2.0         # frames further apart (stamp time): the stream broke, the open action is lost
    reorder_window_s: 1.0
    clock_jump_s: 10.0
    clock_reset_frames: 3        # consecutive increasing stale stamps: the publisher restarted
    diagnostics_period_s: 1.0
    warn_throttle_s: 5.0
    stall_timeout_s: 2.0         # no frame this long (wall): the sensor stream is reported stalled
    caption_timeout_s: 15.0      # a closed action not captioned this long after (wall) is reported lost
robocap_captioner:
  ros__parameters:
    model: ""                    # must be the same bundle as the segmenter's
    beam_size: 5
    length_penalty: 1.0
    diagnostics_period_s: 1.0
    warn_throttle_s: 5.0
