"""LiDAR-inertial mapping (paper §2.1, DESIGN §6.1): the first increment of the LVIO mapper.

- :mod:`~rocksight.mapping.so3` SO(3) exp/log/right Jacobian
- :mod:`~rocksight.mapping.state` the nominal state and its 19-dim error state
- :mod:`~rocksight.mapping.imu` still-start initialisation, propagation with covariance, deskew
- :mod:`~rocksight.mapping.voxel_map` the hash voxel map of planes with their covariances
- :mod:`~rocksight.mapping.esikf` the iterated error-state Kalman update (degeneracy guard)
- :mod:`~rocksight.mapping.lidar_update` the point-to-plane measurement
- :mod:`~rocksight.mapping.odometry` ``LIOdometry.register_frame`` and ``run_odometry``

Not yet: the photometric update, colouring, the map output and the ``rocksight map`` command.
"""
