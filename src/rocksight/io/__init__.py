"""File formats: read and write point clouds and labels by file extension.

``read_cloud(path)`` / ``write_cloud(path, cloud)`` handle PLY, PCD, LAS/LAZ,
NPZ and text (xyz/txt/xyzrgb/csv); ``read_labels(path, n_points)`` reads
per-point labels. Writes are atomic (temporary file + rename).
"""

from rocksight.io.clouds import read_cloud, supported_extensions, write_cloud
from rocksight.io.labels import read_labels

__all__ = ["read_cloud", "read_labels", "supported_extensions", "write_cloud"]
