"""SimRob3D as the `world` role: ground truth, kinematics, range sensors, encoders, moving obstacles, edits."""
