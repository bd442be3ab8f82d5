# Generated from the config classes by: python -m robocap_msgs_py.parameters yaml robocap_sim.node:SimNodeConfig@robocap_sim
# Edit the settings in the code, not this file (then: make params).
/**/robocap_sim:
  ros__parameters:
    # Seed of where the objects start and of every action drawn (layout_seed picks the home); in [0, 2147483647];
    # start-up only
    seed: 0
    # Actions to perform, then stop (0 = endless); >= 0; start-up only
    num_actions: 0
    # Simulated seconds per wall second (> 1 runs faster than real time); in [0.01, 1000]; live
    speed_factor: 1.0
    # frame_id of the camera image and joint state headers; start-up only
    frame_id: "hand_camera_frame"
    # Exit the process once num_actions are done; start-up only
    exit_when_done: true
    # Start simulating only once this many nodes subscribe to the joint states, the images and the base motion
    # (twist or odometry); >= 0; start-up only
    wait_for_subscribers: 0
    # Also hold the simulation until a captioner subscribes to the segmenter's closed actions
    # (so the first action is captioned too); start-up only
    wait_for_captioner: false
    # With wait_for_subscribers: wall seconds to wait after they appear, before the first tick
    # (so that their side of discovery completes too) [s]; in [0, 60]; start-up only
    settle_s: 1.0
    # Simulated seconds the robot holds still before its first action; longer than the segmenter's hold_time_s
    # (3 s), so a segmenter without an end-pose model also knows no action is open
    # (live until the first action starts: a shorter time starts it at the next tick) [s]; in [0, 600]; live
    start_still_s: 4.0
    # Publish the executive's boundary hint (/robot/executive/action_done) at the end of each action
    # (false: segmenters find ends from the stream alone, as with a robot without one); start-up only
    publish_boundaries: true
    # lockstep: joint state, twist and image with one stamp every period; robot_like: a real robot's streams at
    # their own rates (robot_like.*); one of 'lockstep', 'robot_like'; start-up only
    publish_mode: "lockstep"
    # Robot-like publishing (publish_mode robot_like)
    robot_like:
      # Joint states (and odometry) per second of simulated time; a multiple of the observation rate [Hz]; in
      # [1, 1000]; start-up only
      joint_rate_hz: 50.0
      # Camera frames per second of simulated time, on the camera's own clock [Hz]; in [0.5, 120]; start-up only
      camera_rate_hz: 15.0
      # Uniform jitter of each camera stamp around its nominal time [s]; in [0, 0.02]; start-up only
      camera_jitter_s: 0.004
      # Camera image width (the render scaled up by an integer factor); in [160, 3840]; start-up only
      image_width: 640
      # Camera image height; in [120, 2160]; start-up only
      image_height: 480
      # Camera image encoding (raw images); one of 'bgr8', 'rgb8'; start-up only
      encoding: "bgr8"
      # Camera as sensor_msgs/Image (hand_camera/image_raw) or JPEG CompressedImage
      # (hand_camera/image_raw/compressed); one of 'raw', 'compressed'; start-up only
      image_transport: "raw"
      # Chance that any one sample is not published; in [0, 0.5]; start-up only
      drop_probability: 0.0
      # Seed of the joint order, camera clock, jitter and drops; in [0, 2147483647]; start-up only
      seed: 0
      # Joint names shuffled afresh in every JointState (per_message: the hardest case for a subscriber), or one
      # shuffled order for the whole run (fixed: as joint_state_broadcaster and joint_state_publisher publish); one
      # of 'per_message', 'fixed'; start-up only
      joint_order: "per_message"
    # Observation period in simulated seconds (paper: 0.3) [s]; in (0, 10]; start-up only
    period_s: 0.3
    # Relative weights of bring, put, pick_up, drop, go_to_see (one at least > 0); >= 0; start-up only
    action_mix: [1.0, 1.0, 1.0, 1.0, 1.0]
    # Simulated seconds the robot holds still between two actions in endless use; longer than the segmenter's
    # hold_time_s (3 s), so that stillness alone separates actions [s]; in [0, 600]; live
    idle_between_actions_s: 4.0
    # Home layout: -1 the default home of the paper; a seed >= 0 a drawn variant
    # (furniture moved and resized, objects in other shades, sizes and textures; robocap_sim.catalog.home_layout);
    # in [-1, 2147483647]; start-up only
    layout_seed: -1
