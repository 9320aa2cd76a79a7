"""The model: the vehicle's kinematics, the world, the field and its critical points, the
vector maths and the limits every number is checked against."""
