# The DaFoEs rig's own topics (what `bag2dataset` uses without --mapping).
layout: rig
state: {native: true, topic: /rig/state}      # dafoes_msgs/RigState: all 26 values (paper Eq. 1)
force:
  topic: /force/compensated                   # geometry_msgs/WrenchStamped, paper Eq. 2
  frame: forceps_tip
  sign: [1, 1, 1]
image:
  topic: /camera/color/image_raw              # sensor_msgs/Image
  camera_info: /camera/color/camera_info
extrinsics:
  topic: /tf_static
  base: elfin_base_link                       # camera: the CameraInfo frame
