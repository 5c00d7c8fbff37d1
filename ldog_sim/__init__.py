"""PyBullet simulation of LittleDog: torque-controlled joints, foot forces, IMU, terrain."""
