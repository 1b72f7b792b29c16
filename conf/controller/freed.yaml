# Joints left free: zero motor torque, only the model's passive stiffness and damping.
name: freed
