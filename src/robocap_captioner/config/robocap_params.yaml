# Generated from the config classes by: python -m robocap_msgs_py.parameters yaml robocap_segmenter.node:SegmenterNodeConfig@robocap_segmenter robocap_captioner.node:CaptionerNodeConfig@robocap_captioner
# Edit the settings in the code, not this file (then: make params).
/**/robocap_segmenter:
  ros__parameters:
    # Model bundle directory; empty = the default bundle shipped with robocap_captioner; give the captioner the same
    # one; start-up only
    model: ""
    # Close actions on the executive's boundary hints (/robot/executive/action_done) when they are published;
    # start-up only
    use_boundary_topic: true
    # Period of /diagnostics reports [s]; in [0.05, 60]; start-up only
    diagnostics_period_s: 1.0
    # Least time between two warnings about rejected messages [s]; in [0, 3600]; start-up only
    warn_throttle_s: 5.0
    # No frame for this long (wall time) while frames were flowing: the sensor stream is reported stalled [s]; in
    # (0, 3600]; start-up only
    stall_timeout_s: 2.0
    # 0: every joint state, base velocity and image is handled as it arrives (one executor wake-up each). > 0: they
    # are queued (intake_queue_depth; images: 50) and taken by the node's intake thread every this many seconds
    # (wall time) and before each boundary hint, in one batch handled in publication order: no executor wake-up
    # (about 1 ms of CPU each in Python) per message, and a frame is formed up to one period later; the thread
    # publishes /diagnostics too [s]; in [0, 1]; start-up only
    intake_poll_period_s: 0.0
    # With intake_poll_period_s > 0: joint states (and base velocities) queued between two batches; more are dropped
    # by DDS, oldest first; in [1, 10000]; start-up only
    intake_queue_depth: 200
    # A closed action with no caption detail this long (wall time) after it was published is reported lost [s]; in
    # (0, 3600]; start-up only
    caption_timeout_s: 15.0
    # A frame missing its image or joints this long (stamp time) after newer stamps arrived is dropped [s]; in
    # (0, 60]; start-up only
    reorder_window_s: 1.0
    # A stamp this far behind the newest one means the publisher's clock restarted: start afresh [s]; > 0; start-up
    # only
    clock_jump_s: 10.0
    # This many consecutive increasing JointState stamps behind the last frame also mean a clock restart
    # (a publisher whose clock went back by less than clock_jump_s); >= 2; start-up only
    clock_reset_frames: 3
    # Joint positions at a tick: interpolated between the joint states around it, or the latest one before it
    # (hold); one of 'interpolate', 'hold'; start-up only
    joint_sampling: "interpolate"
    # The robot's joint names renamed onto the model's: ['my_arm_lift:=arm_lift_joint', ...]; start-up only
    # joint_map: []  (empty by default: ROS cannot type an empty list)
    # Base velocity from a geometry_msgs/Twist (base_velocity) or a nav_msgs/Odometry's twist (odom); one of
    # 'twist', 'odometry'; start-up only
    twist_source: "twist"
    # Camera as sensor_msgs/Image (hand_camera/image_raw) or CompressedImage jpeg/png
    # (hand_camera/image_raw/compressed); one of 'raw', 'compressed'; start-up only
    image_transport: "raw"
    # A joint whose latest position is older than this at a tick holds the frame back [s]; in (0, 60]; start-up only
    max_joint_age_s: 0.5
    # The latest image older than this at a tick holds the frame back [s]; in (0, 60]; start-up only
    max_image_age_s: 0.5
    # The latest base velocity older than this at a tick holds the frame back [s]; in (0, 60]; start-up only
    max_twist_age_s: 1.0
    # A model joint that no joint state has named after this long of joint states is reported missing
    # (one error line; /diagnostics missing_joints) [s]; in (0, 3600]; start-up only
    missing_joint_after_s: 2.0
    # A joint state this close to a tick is taken as the tick (lockstep publishers keep their own stamps) [s]; in
    # [0, 1]; start-up only
    snap_s: 0.002
    # Still this long (stamp time) after the last motion: the action has ended; must exceed the pauses inside an
    # action [s]; in [0.1, 60]; live
    hold_time_s: 3.0
    # Largest per-frame joint change that counts as still [rad or m]; > 0; live
    joint_tolerance: 0.002
    # Largest base speed component that counts as still [m/s, rad/s]; > 0; live
    twist_tolerance: 0.005
    # Moving bursts shorter than this many frames are jitter, not actions; >= 1; live
    min_action_frames: 3
    # An action still open after this long is closed anyway [s]; > 0; start-up only
    max_action_s: 180.0
    # With the bundle's end-pose model and no boundary hints: still this many frames in an end pose ends the action,
    # and a segmenter joining a stream syncs (0: stillness for hold_time_s only); >= 0; live
    end_pose_frames: 2
    # With executive boundary hints present, stillness closes an action only after hold_time_s times this; >= 1;
    # live
    boundary_fallback_factor: 4.0
    # Consecutive frames further apart than this (stamp time): the stream was interrupted, an open action is dropped
    # as lost and the segmenter re-synchronises [s]; in (0, 600]; start-up only
    max_frame_gap_s: 2.0
/**/robocap_captioner:
  ros__parameters:
    # Model bundle directory; empty = the default bundle shipped with robocap_captioner; must be the same bundle as
    # the segmenter's; start-up only
    model: ""
    # Beam width of caption decoding (1 = greedy); in [1, 20]; live
    beam_size: 5
    # Beam ranking: sum of log-probabilities / length ** length_penalty (0 favours short captions); in [0, 5]; live
    length_penalty: 1.0
    # Period of /diagnostics reports [s]; in [0.05, 60]; start-up only
    diagnostics_period_s: 1.0
    # Least time between two warnings about rejected messages [s]; in [0, 3600]; start-up only
    warn_throttle_s: 5.0
