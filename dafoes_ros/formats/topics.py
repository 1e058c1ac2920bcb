"""Default topic names of the rig graph: the nodes publish on them (each lets a parameter
override its own), the recorder records them and the converter reads them."""

CAMERA_IMAGE = '/camera/color/image_raw'  # sensor_msgs/Image, 30 Hz
CAMERA_INFO = '/camera/color/camera_info'  # sensor_msgs/CameraInfo
RIG_STATE = '/rig/state'  # dafoes_msgs/RigState, 200 Hz (paper Eq. 1)
HAPTIC_STATE = '/haptic/state'  # dafoes_msgs/HapticState
HAPTIC_FEEDBACK = '/haptic/force_feedback'  # geometry_msgs/WrenchStamped, to the Touch X
FORCEPS_STATE = '/forceps/state'  # dafoes_msgs/ForcepsState
FORCEPS_COMMAND = '/forceps/command'  # dafoes_msgs/ForcepsCommand
ROBOT_JOINT_STATES = '/robot/joint_states'  # sensor_msgs/JointState, measured
ROBOT_SERVO_COMMAND = '/robot/servo_command'  # sensor_msgs/JointState, sent by teleop; elfin_driver's input
ROBOT_EE_POSE = '/robot/ee_pose'  # geometry_msgs/PoseStamped, forceps tip in base frame
FT_RAW = '/ft/raw'  # geometry_msgs/WrenchStamped, sensor frame, uncompensated
FORCE_COMPENSATED = '/force/compensated'  # geometry_msgs/WrenchStamped, paper Eq. 2
FORCE_ESTIMATED = '/force/estimated'  # geometry_msgs/WrenchStamped, from the network
DIAGNOSTICS = '/diagnostics'  # diagnostic_msgs/DiagnosticArray
TF_STATIC = '/tf_static'  # tf2_msgs/TFMessage, transient-local: the calibrated camera pose
