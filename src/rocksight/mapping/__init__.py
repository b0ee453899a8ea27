"""LiDAR-inertial mapping (paper §2.1, DESIGN §6.1): the LVIO mapper.

- :mod:`~rocksight.mapping.so3` SO(3) exp/log/right Jacobian
- :mod:`~rocksight.mapping.state` the nominal state and its 19-dim error state
- :mod:`~rocksight.mapping.imu` still-start initialisation, propagation with covariance, deskew
- :mod:`~rocksight.mapping.voxel_map` the hash voxel map of planes with their covariances
- :mod:`~rocksight.mapping.esikf` the iterated error-state Kalman update (degeneracy guard)
- :mod:`~rocksight.mapping.lidar_update` the point-to-plane measurement
- :mod:`~rocksight.mapping.odometry` ``LIOdometry.register_frame``, the LiDAR-only ``LOdometry``,
  the lost-track ``TrackMonitor`` and ``run_odometry``
- :mod:`~rocksight.mapping.lvio` ``LVIOdometry``: the camera's photometric update on top of the LIO
- :mod:`~rocksight.mapping.colouring` the map's colours from the images
- :mod:`~rocksight.mapping.pipeline` ``MappingPipeline`` (``rocksight map``): modes, the output map
  (2.6), the trajectory and the summary
"""
