"""The 7-DoF Panda environment: kinematics (Pinocchio), differential IK, surfaces, F/T sensor.

Kept import-light on purpose: import the submodules you need
(``avic.envs.arm.kinematics``, ``avic.envs.arm.ik``, ...); nothing here loads MuJoCo.
"""
