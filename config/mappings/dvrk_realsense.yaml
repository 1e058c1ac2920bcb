# A dVRK PSM (dVRK 2.x CRTK topics) filmed by a RealSense through realsense-ros 4.x, with an
# F/T sensor publishing geometry_msgs/WrenchStamped: the 54-slot generalized state, written
# in the dVRK layout (labels_0.txt + imageset_0/), which `--format dvrk` reads.
layout: generalized
clock: /PSM1/measured_js                      # one state row per joint-state message
tolerance_ms: 20                              # other sources: their latest sample this close before a row
state:
  - {slots: pose, topic: /PSM1/measured_cp, field: pose}                  # PoseStamped: position + quaternion
  - {slots: joints, topic: /PSM1/measured_js, field: position}            # JointState: 6 arm joints -> slots 19-24
  - {slots: joints, topic: /PSM1/jaw/measured_js, field: position, offset: 6}   # the jaw -> slot 25
  - {slots: joint_velocities, topic: /PSM1/measured_js, field: velocity}
  - {slots: joint_torques, topic: /PSM1/measured_js, field: effort}
  - {slots: desired_joints, topic: /PSM1/setpoint_js, field: position}
  - {slots: force_sensor, topic: /ft_sensor/wrench, field: wrench}          # the F/T in the state, as the dVRK data has it
force:
  topic: /ft_sensor/wrench                    # the label
  frame: ft_sensor                            # recorded as is, not rotated
  sign: [1, 1, 1]                             # e.g. [-1, -1, -1] for a sensor reporting the reaction force
image:
  topic: /camera/camera/color/image_raw/compressed   # sensor_msgs/CompressedImage (JPEG); or .../image_raw
  camera_info: /camera/camera/color/camera_info
extrinsics:
  topic: /tf_static
  base: PSM1_base
  camera: camera_color_optical_frame
