"""The hash voxel map of planes (paper (2.5); VoxelMap / FAST-LIVO2, DESIGN §6.1).

Space is cut into hashed root voxels (``root_size``, int64 keys). A voxel
collects points until it has ``min_points``; then it fits a plane to them. If
the points are a plane (their RMS distance to it, the thickness, exceeds what
their own noise along the normal explains by at most ``max_thickness``:
``thickness^2 - mean(n^T Sigma_i n) <= max_thickness^2``; no point lies farther
from the plane than ``max_thickness`` plus three of its own sigmas; and the
normal is determined to ``max_normal_sigma``), the voxel keeps that plane with
its uncertainty; otherwise it splits into its 8 children (an octree, at most
``max_levels`` levels) and hands its points down. A voxel stops collecting at
``max_points`` points (its plane is then frozen and its points freed), so
memory per voxel is bounded; :meth:`VoxelMap.remove_far` drops voxels far
from the robot, so memory over a long run is bounded too.

Each plane carries the covariance of its normal ``n`` and centre ``q`` (6x6),
propagated from the covariances of the points that made it (VoxelMap,
Yuan et al. 2022)::

    q = mean(p_i),  C = mean((p_i - q)(p_i - q)^T) = U diag(l0 <= l1 <= l2) U^T,  n = u0
    dq/dp_i = I / N
    dn/dp_i = sum_{m=1,2} u_m [ (p_i - q)^T (u_m u0^T + u0 u_m^T) ] / (N (l0 - l_m))
    Sigma_nq = sum_i J_i Sigma_i J_i^T

and each point's covariance comes from the LiDAR's range and bearing noise
(:func:`point_covariances`).

Storage is struct-of-arrays: a node table (one row per voxel at any level,
looked up by binary search in its sorted keys) and a pool of the points of
voxels still collecting. Grouping is by sort, so each scan's insert is a few
vectorised passes, not a Python loop per point or per voxel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["VoxelMap", "PlaneMatches", "plane_covariances", "point_covariances", "voxel_keys"]

COLLECTING, PLANE, SPLIT, NONPLANE = 0, 1, 2, 3
_BITS = 20
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1


def point_covariances(xyz_sensor: np.ndarray, range_noise: float, bearing_noise: float) -> np.ndarray:
    """(N, 3, 3) covariance of each point from its range and bearing noise, in the sensor frame.

    A return at range r along the unit bearing d has ``Sigma = s_r^2 d d^T + (r s_b)^2 (I - d d^T)``:
    ``range_noise`` s_r in m along the ray, ``bearing_noise`` s_b in rad across it.
    """
    xyz_sensor = np.asarray(xyz_sensor, dtype=np.float64)
    r = np.linalg.norm(xyz_sensor, axis=1)
    d = xyz_sensor / np.maximum(r, 1e-9)[:, None]
    ddT = d[:, :, None] * d[:, None, :]
    across = (r * bearing_noise) ** 2
    return range_noise**2 * ddT + across[:, None, None] * (np.eye(3) - ddT)


def plane_covariances(d: np.ndarray, cov: np.ndarray, group: np.ndarray, n: np.ndarray, lam: np.ndarray,
                      U: np.ndarray) -> np.ndarray:
    """(P, 6, 6) covariance of (normal, centre) of P plane fits from their points' covariances.

    Parameters
    ----------
    d : (K, 3) each point minus its plane's centre, m
    cov : (K, 3, 3) each point's covariance, m^2
    group : (K,) int, the plane (0..P-1) of each point, sorted
    n : (P,) points per plane
    lam, U : (P, 3), (P, 3, 3) the scatter's ascending eigenvalues and eigenvectors (columns)
    """
    # Jn_i = sum_m (c_m u_m) row_im^T with c_m = 1 / (N (l0 - l_m)) and u_m per plane, so the sums over a
    # plane's points need only per-point scalars row_im^T C_i row_im' and vectors C_i row_im:
    #   sum_i Jn_i C_i Jn_i^T = sum_mm' (sum_i row_im^T C_i row_im') (c_m u_m)(c_m' u_m')^T
    #   sum_i Jn_i C_i        = sum_m (c_m u_m) (sum_i C_i row_im)^T            (C_i symmetric)
    u = np.take(U, group, axis=0)                                  # (K, 3, 3)
    a = np.einsum("ki,kij->kj", d, u)                              # (p_i - q) . u_m, m = 0, 1, 2
    row1 = a[:, 1, None] * u[:, :, 0] + a[:, 0, None] * u[:, :, 1]  # (p_i - q)^T (u_m u0^T + u0 u_m^T)
    row2 = a[:, 2, None] * u[:, :, 0] + a[:, 0, None] * u[:, :, 2]
    C1, C2 = np.einsum("kij,kj->ki", cov, row1), np.einsum("kij,kj->ki", cov, row2)
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    s = np.add.reduceat(np.column_stack([np.einsum("ki,ki->k", row1, C1), np.einsum("ki,ki->k", row1, C2),
                                         np.einsum("ki,ki->k", row2, C2), C1, C2]), starts, axis=0)
    v1 = U[:, :, 1] / np.minimum((lam[:, 0] - lam[:, 1]) * n, -1e-12)[:, None]   # c_m u_m, N (l0 - l_m) < 0
    v2 = U[:, :, 2] / np.minimum((lam[:, 0] - lam[:, 2]) * n, -1e-12)[:, None]
    outer = lambda x, y: x[:, :, None] * y[:, None, :]
    v12 = outer(v1, v2)
    out = np.empty((len(n), 6, 6))
    out[:, :3, :3] = (s[:, 0, None, None] * outer(v1, v1) + s[:, 1, None, None] * (v12 + np.swapaxes(v12, 1, 2))
                      + s[:, 2, None, None] * outer(v2, v2))
    out[:, :3, 3:] = (outer(v1, s[:, 3:6]) + outer(v2, s[:, 6:9])) / n[:, None, None]
    out[:, 3:, :3] = np.swapaxes(out[:, :3, 3:], 1, 2)
    out[:, 3:, 3:] = np.add.reduceat(cov, starts, axis=0) / (n**2)[:, None, None]
    return out


def voxel_keys(xyz: np.ndarray, size: float, level: int | np.ndarray = 0) -> np.ndarray:
    """(N,) int64 hash keys of the voxels of edge ``size`` containing ``xyz`` (N, 3).

    The key packs the level (2 bits) and the integer coordinates (20 bits each, so
    +-2^19 voxels per axis: 65 km at 12.5 cm).
    """
    c = np.floor(np.asarray(xyz, dtype=np.float64) / size).astype(np.int64) + _OFFSET
    if np.any((c < 0) | (c > _MASK)):
        raise ValueError("points beyond the voxel map's coordinate range")
    level = np.asarray(level, dtype=np.int64)
    return (level << (3 * _BITS)) | (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]


def _key_centres(keys: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    c = np.stack([(keys >> (2 * _BITS)) & _MASK, (keys >> _BITS) & _MASK, keys & _MASK], axis=1) - _OFFSET
    return (c + 0.5) * sizes[:, None]


class _Table:
    """Growable struct-of-arrays with amortised O(1) appends."""

    def __init__(self, columns: dict[str, tuple[tuple[int, ...], type]]):
        self._spec = columns
        self.n = 0
        self._data = {name: np.zeros((16,) + shape, dtype) for name, (shape, dtype) in columns.items()}

    def __getattr__(self, name: str) -> np.ndarray:
        data = self.__dict__.get("_data")
        if data is None or name not in data:
            raise AttributeError(name)
        return data[name][: self.n]

    def append(self, count: int) -> np.ndarray:
        """Rows for ``count`` new zeroed entries."""
        need = self.n + count
        cap = len(next(iter(self._data.values())))
        if need > cap:
            new_cap = max(need, 2 * cap)
            for name, arr in self._data.items():
                grown = np.zeros((new_cap,) + arr.shape[1:], arr.dtype)
                grown[: self.n] = arr[: self.n]
                self._data[name] = grown
        rows = np.arange(self.n, need)
        for arr in self._data.values():
            arr[self.n:need] = 0
        self.n = need
        return rows

    def keep(self, mask: np.ndarray) -> np.ndarray:
        """Compact to the rows in ``mask``; returns old row -> new row (-1 for dropped)."""
        remap = np.full(self.n, -1, dtype=np.int64)
        kept = np.flatnonzero(mask)
        remap[kept] = np.arange(len(kept))
        for name, arr in self._data.items():
            arr[: len(kept)] = np.take(arr, kept, axis=0)      # np.take: faster than a fancy index on rows
        self.n = len(kept)
        return remap


@dataclass(frozen=True, eq=False)
class PlaneMatches:
    """The planes matched to query points.

    index : (M,) int64, the query points that found a plane
    normal, centre : (M, 3) the plane's unit normal and centre (world, m)
    cov : (M, 6, 6) covariance of (normal, centre)
    row : (M,) int64, the matched voxel's row (points sharing it share its plane's error), or None
    """

    index: np.ndarray
    normal: np.ndarray
    centre: np.ndarray
    cov: np.ndarray
    row: np.ndarray | None = None


class VoxelMap:
    """Hashed octree voxels holding plane estimates; points inserted in batches.

    Parameters
    ----------
    root_size : m, edge of the root voxels
    max_levels : octree levels including the root (3: voxels of size, size/2, size/4)
    min_points : points a voxel needs before it fits a plane
    max_points : points after which a voxel stops collecting (plane frozen, points freed)
    max_thickness : m, a voxel is a plane when its surface is rougher than its points' noise
        explains by at most this (RMS): the sensor's noise is allowed for, its surface's not
    max_normal_sigma : rad, and when its normal's standard deviation is at most this
        (a thin sliver of points whose normal they do not fix keeps collecting)
    refit_growth : a plane is refitted when its points have grown by this factor since its last fit
    max_voxels : a cap on the voxels held (0: none): beyond it the roots no scan touched for longest are
        dropped (whole octrees, down to 90 % of the cap), so memory stays bounded whatever the world's
        size or however often planes split on revisits; see :meth:`remove_far` for the radius
    """

    def __init__(self, *, root_size: float = 0.5, max_levels: int = 3, min_points: int = 5,
                 max_points: int = 100, max_thickness: float = 0.01, max_normal_sigma: float = 0.1,
                 refit_growth: float = 1.25, max_voxels: int = 0):
        if not 1 <= max_levels <= 3:
            raise ValueError("max_levels must be 1, 2 or 3")
        if min_points < 3 or max_points < min_points:
            raise ValueError("need 3 <= min_points <= max_points")
        self.root_size = float(root_size)
        self.max_levels = int(max_levels)
        self.min_points = int(min_points)
        self.max_points = int(max_points)
        self.max_thickness = float(max_thickness)
        self.max_normal_sigma = float(max_normal_sigma)
        self.refit_growth = float(refit_growth)
        if max_voxels < 0:
            raise ValueError("max_voxels must be >= 0")
        self.max_voxels = int(max_voxels)
        self._stamp = 0         # inserts so far: a node's "touched" is the last insert that reached it
        self.nodes = _Table({"key": ((), np.int64), "level": ((), np.int8), "state": ((), np.int8),
                             "frozen": ((), bool), "count": ((), np.int32), "normal": ((3,), np.float64),
                             "centre": ((3,), np.float64), "cov": ((6, 6), np.float64),
                             "thickness": ((), np.float64), "fitted": ((), np.int32), "touched": ((), np.int64)})
        self.pool = _Table({"xyz": ((3,), np.float64), "cov": ((3, 3), np.float64), "node": ((), np.int64)})
        self._sorted_keys = np.zeros(0, np.int64)
        self._sorted_rows = np.zeros(0, np.int64)
        self._dead_points = 0   # pool rows already freed (node -1), compacted in bulk
        # remove_far's cheap schedule: every root centre is within _reach of _anchor (kept by insert)
        self._anchor: np.ndarray | None = None
        self._reach = 0.0

    # ------------------------------------------------------------------ queries

    def __len__(self) -> int:
        """Number of voxels (any level)."""
        return self.nodes.n

    @property
    def n_planes(self) -> int:
        return int(np.count_nonzero(self.nodes.state == PLANE))

    def planes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every plane: normals (P, 3), centres (P, 3), covariances (P, 6, 6), voxel sizes (P,), m."""
        rows = np.flatnonzero(self.nodes.state == PLANE)
        return (self.nodes.normal[rows], self.nodes.centre[rows], self.nodes.cov[rows],
                self.root_size / 2.0 ** self.nodes.level[rows])

    def _lookup(self, keys: np.ndarray) -> np.ndarray:
        if len(self._sorted_keys) == 0:
            return np.full(len(keys), -1, np.int64)
        if len(keys) > 1024:
            head = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
            if len(head) < 0.75 * len(keys):        # scan-ordered points: runs share a voxel, look up each once
                return np.repeat(self._lookup(np.take(keys, head)), np.diff(np.r_[head, len(keys)]))
            order = np.argsort(keys)                # binary searches in key order stay in cache: ~3x faster
            i = np.empty(len(keys), np.int64)
            i[order] = np.searchsorted(self._sorted_keys, np.take(keys, order))
        else:
            i = np.searchsorted(self._sorted_keys, keys)
        i = np.minimum(i, len(self._sorted_keys) - 1)
        found = self._sorted_keys[i] == keys
        return np.where(found, self._sorted_rows[i], -1)

    def _reindex(self) -> None:
        order = np.argsort(self.nodes.key, kind="stable")
        self._sorted_keys = self.nodes.key[order].copy()
        self._sorted_rows = order.astype(np.int64)

    def leaf_rows(self, xyz: np.ndarray) -> np.ndarray:
        """(N,) row of the deepest existing voxel containing each point that holds a plane, or -1."""
        xyz = np.asarray(xyz, dtype=np.float64)
        out = np.full(len(xyz), -1, np.int64)
        todo = np.arange(len(xyz))
        for level in range(self.max_levels):
            if len(todo) == 0:
                break
            rows = self._lookup(voxel_keys(np.take(xyz, todo, axis=0), self.root_size / 2**level, level))
            state = np.where(rows >= 0, self.nodes.state[np.maximum(rows, 0)], -1)
            is_plane = state == PLANE
            out[todo[is_plane]] = rows[is_plane]
            todo = todo[state == SPLIT]
        return out

    def accepting(self, xyz: np.ndarray) -> np.ndarray:
        """(N,) bool: the points :meth:`insert` would use (their voxel is not frozen).

        Lets a caller skip the work of preparing points (their covariances) that a
        full voxel would ignore.
        """
        xyz = np.asarray(xyz, dtype=np.float64)
        out = np.ones(len(xyz), bool)
        todo = np.arange(len(xyz)) if self.nodes.n else np.zeros(0, np.int64)
        for level in range(self.max_levels):
            if len(todo) == 0:
                break
            rows = self._lookup(voxel_keys(xyz[todo], self.root_size / 2**level, level))
            found = rows >= 0
            safe = np.maximum(rows, 0)
            out[todo[found & self.nodes.frozen[safe]]] = False
            todo = todo[found & (self.nodes.state[safe] == SPLIT)]
        return out

    def match(self, xyz: np.ndarray) -> PlaneMatches:
        """The plane of the voxel each world point (N, 3) falls in (points without one are left out)."""
        rows = self.leaf_rows(xyz)
        index = np.flatnonzero(rows >= 0)
        r = rows[index]
        return PlaneMatches(index, self.nodes.normal[r], self.nodes.centre[r], self.nodes.cov[r], r)

    # ------------------------------------------------------------------ updates

    def insert(self, xyz: np.ndarray, cov: np.ndarray) -> None:
        """Add world points ``xyz`` (N, 3), m, with covariances ``cov`` (N, 3, 3), m^2."""
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        cov = np.asarray(cov, dtype=np.float64).reshape(-1, 3, 3)
        self._stamp += 1
        if len(xyz):                                                # a root's centre is within half its
            if self._anchor is None:                                # diagonal of any of its points
                self._anchor = xyz[0].copy()
            d = xyz - self._anchor
            self._reach = max(self._reach, float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))
                              + 0.5 * np.sqrt(3.0) * self.root_size)
        for level in range(self.max_levels):
            if len(xyz) == 0:
                break
            size = self.root_size / 2**level
            keys = voxel_keys(xyz, size, level)
            rows = self._rows_creating(keys, level)
            self.nodes.touched[rows] = self._stamp
            state = self.nodes.state[rows]
            down = state == SPLIT                                   # children take these points
            here = ~down & ~self.nodes.frozen[rows]                 # frozen voxels ignore new points
            touched, overflow = self._add_to_pool(np.compress(here, xyz, axis=0), np.compress(here, cov, axis=0),
                                                  rows[here])
            split_rows, frozen_rows = self._refit(touched)
            moved = (np.flatnonzero(self._of_nodes(self.pool.node, split_rows)) if len(split_rows)
                     else np.zeros(0, np.int64))                    # a voxel that split hands its points down,
            late = np.flatnonzero(here)[overflow]                   # with those of this batch beyond its cap
            late = late[self._of_nodes(rows[late], split_rows)]
            xyz = np.concatenate([np.compress(down, xyz, axis=0), np.take(self.pool.xyz, moved, axis=0),
                                  np.take(xyz, late, axis=0)])
            cov = np.concatenate([np.compress(down, cov, axis=0), np.take(self.pool.cov, moved, axis=0),
                                  np.take(cov, late, axis=0)])
            if len(frozen_rows) or len(moved):                     # frozen voxels free their points
                free = self._of_nodes(self.pool.node, frozen_rows)
                free[moved] = True
                self._free_points(free)
        if self.max_voxels and self.nodes.n > self.max_voxels:
            self._drop_least_recent(int(0.9 * self.max_voxels))

    def _of_nodes(self, node: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(K,) bool: whether each node row in ``node`` (-1: none) is one of ``rows`` (``np.isin`` by a mask
        over the node table: a gather, not a sort)."""
        if not len(rows):
            return np.zeros(len(node), bool)
        mark = np.zeros(self.nodes.n + 1, bool)                     # the last entry, never set, is mark[-1]
        mark[rows] = True
        return np.take(mark, node)

    def _free_points(self, mask: np.ndarray) -> None:
        """Release pool points (marked dead, node -1); the pool is compacted when half of it is dead."""
        self.pool.node[mask] = -1
        self._dead_points += int(np.count_nonzero(mask))
        if self._dead_points > self.pool.n // 2:
            self.pool.keep(self.pool.node >= 0)
            self._dead_points = 0

    def _rows_creating(self, keys: np.ndarray, level: int) -> np.ndarray:
        rows = self._lookup(keys)
        missing = rows < 0
        if np.any(missing):
            new_keys = np.unique(keys[missing])
            new_rows = self.nodes.append(len(new_keys))
            self.nodes.key[new_rows] = new_keys
            self.nodes.level[new_rows] = level
            at = np.searchsorted(self._sorted_keys, new_keys)             # sorted, none present: merge them in
            self._sorted_keys = np.insert(self._sorted_keys, at, new_keys)
            self._sorted_rows = np.insert(self._sorted_rows, at, new_rows)
            rows = self._lookup(keys)
        return rows

    def _add_to_pool(self, xyz: np.ndarray, cov: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Append points to their voxels' pools up to ``max_points``.

        Returns the voxels that got any, and the indices of the points beyond the cap.
        """
        if len(rows) == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        order = np.argsort(rows, kind="stable")
        rows_sorted = rows[order]
        uniq, first, counts = np.unique(rows_sorted, return_index=True, return_counts=True)
        rank = np.arange(len(rows_sorted)) - np.repeat(first, counts)        # rank within its voxel
        room = self.max_points - self.nodes.count[rows_sorted]
        take = order[rank < room]
        self.pool.append(len(take))
        new = slice(self.pool.n - len(take), self.pool.n)                    # the appended rows
        self.pool.xyz[new] = np.take(xyz, take, axis=0)
        self.pool.cov[new] = np.take(cov, take, axis=0)
        self.pool.node[new] = rows[take]
        np.add.at(self.nodes.count, rows[take], 1)
        return np.unique(rows[take]), order[rank >= room]

    def _refit(self, touched: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Refit the planes of the ``touched`` voxels; returns the voxels that split and those now frozen.

        A voxel is refitted while it is still collecting, when its points have grown by
        ``refit_growth`` since its last fit, and when it reaches ``max_points`` (its final fit).
        """
        nodes = self.nodes
        count = nodes.count[touched]
        due = ((nodes.state[touched] == COLLECTING) | (count >= self.refit_growth * nodes.fitted[touched])
               | (count >= self.max_points))
        ready = touched[(count >= self.min_points) & due]
        none = np.zeros(0, np.int64)
        if len(ready) == 0:
            return none, none
        in_ready = self._of_nodes(self.pool.node, ready)
        pidx = np.flatnonzero(in_ready)
        pidx = pidx[np.argsort(self.pool.node[pidx], kind="stable")]
        node_of = self.pool.node[pidx]
        groups, first, counts = np.unique(node_of, return_index=True, return_counts=True)
        p = np.take(self.pool.xyz, pidx, axis=0)
        n_pts = counts.astype(np.float64)
        q = np.add.reduceat(p, first, axis=0) / n_pts[:, None]
        g = np.repeat(np.arange(len(groups)), counts)
        d = p - np.take(q, g, axis=0)
        C = np.add.reduceat(d[:, :, None] * d[:, None, :], first, axis=0) / n_pts[:, None, None]
        lam, U = np.linalg.eigh(C)                                           # ascending: U[:, :, 0] = normal
        thickness = np.sqrt(np.maximum(lam[:, 0], 0.0))
        # the points fit a plane: thin overall, and no point off the slab |r| <= max_thickness + 3 sigma_i
        # (a second surface clipping the voxel is thin on average but lies far off the slab)
        cov_pts = np.take(self.pool.cov, pidx, axis=0)
        normal = np.take(U[:, :, 0], g, axis=0)
        r = np.einsum("ki,ki->k", d, normal)
        sigma = np.sqrt(np.einsum("ki,kij,kj->k", normal, cov_pts, normal))
        off_slab = np.abs(r) > self.max_thickness + 3.0 * sigma
        # the roughness beyond what the points' own noise explains: thickness^2 - mean sigma^2
        noise2 = np.bincount(g, sigma**2, len(groups)) / n_pts
        excess = np.sqrt(np.maximum(thickness**2 - noise2, 0.0))
        is_plane = (excess <= self.max_thickness) & (np.bincount(g, off_slab, len(groups)) == 0)
        plane_groups = np.flatnonzero(is_plane)
        plane_cov = np.zeros((len(groups), 6, 6))
        if len(plane_groups):
            sel = is_plane[g]
            plane_cov[plane_groups] = plane_covariances(
                np.compress(sel, d, axis=0), np.compress(sel, cov_pts, axis=0), np.searchsorted(plane_groups, g[sel]),
                n_pts[plane_groups], lam[plane_groups], U[plane_groups])
        # a thin set whose normal its points do not fix (a sliver, a line of points) keeps collecting
        normal_sigma = np.sqrt(np.trace(plane_cov[:, :3, :3], axis1=1, axis2=2))
        undetermined = is_plane & (normal_sigma > self.max_normal_sigma)
        is_plane &= ~undetermined
        can_split = nodes.level[groups] < self.max_levels - 1
        state = np.where(is_plane, PLANE, np.where(can_split, SPLIT, NONPLANE)).astype(np.int8)
        state[undetermined] = COLLECTING
        nodes.state[groups] = state
        nodes.thickness[groups] = thickness
        nodes.centre[groups] = q
        nodes.normal[groups] = U[:, :, 0]
        nodes.cov[groups] = plane_cov
        nodes.fitted[groups] = nodes.count[groups]
        # voxels that reached their cap stop collecting: the plane is frozen (the caller frees the points)
        full = (nodes.count[groups] >= self.max_points) & (state != SPLIT)
        nodes.frozen[groups[full]] = True
        return groups[state == SPLIT], groups[full]

    def remove_far(self, centre: np.ndarray, radius: float) -> int:
        """Drop every voxel whose root voxel's centre is farther than ``radius`` (m) from ``centre`` (3,).

        Returns the number of voxels dropped. A whole root goes at once, so no
        octree is left without its parent. The pass over the voxels runs only when
        a root can be beyond the radius (every root centre is within a bound kept
        by :meth:`insert` of the last pass's centre).
        """
        if self.nodes.n == 0:
            return 0
        centre = np.asarray(centre, dtype=np.float64)
        if self._anchor is not None and \
                self._reach + float(np.linalg.norm(centre - self._anchor)) < radius * (1.0 - 1e-9):
            return 0
        sizes = self.root_size / 2.0 ** self.nodes.level
        centres = _key_centres(self.nodes.key, sizes)
        roots = (np.floor(centres / self.root_size) + 0.5) * self.root_size
        dist = np.linalg.norm(roots - centre, axis=1)
        keep = dist <= radius
        self._anchor, self._reach = centre.copy(), float(dist[keep].max()) if keep.any() else 0.0
        return self._keep(keep)

    def _root_keys(self) -> np.ndarray:
        """(V,) the key of each voxel's root voxel."""
        sizes = self.root_size / 2.0 ** self.nodes.level
        centres = _key_centres(self.nodes.key, sizes)
        return voxel_keys(centres, self.root_size)

    def _drop_least_recent(self, target: int) -> int:
        """Drop the roots (with their octrees) that no insert touched for longest until at most ``target``
        voxels are left (roots the last insert touched stay); returns the voxels dropped."""
        roots, inverse = np.unique(self._root_keys(), return_inverse=True)
        last = np.zeros(len(roots), np.int64)
        np.maximum.at(last, inverse, self.nodes.touched)
        size = np.bincount(inverse, minlength=len(roots))
        order = np.argsort(last, kind="stable")                    # least recently touched first
        excess = self.nodes.n - target
        n_drop = int(np.searchsorted(np.cumsum(size[order]), excess)) + 1
        drop = order[:n_drop]
        drop = drop[last[drop] < self._stamp]                      # never what the last insert touched
        gone = np.zeros(len(roots), bool)
        gone[drop] = True
        return self._keep(~gone[inverse])                          # (the radius bound holds for a subset)

    def _keep(self, keep: np.ndarray) -> int:
        """Keep the voxels in ``keep`` (V,) bool (whole octrees), their points and index; returns how many went."""
        dropped = int(np.count_nonzero(~keep))
        if dropped:
            remap = self.nodes.keep(keep)
            node = self.pool.node
            new_node = np.where(node >= 0, remap[np.maximum(node, 0)], -1)
            self.pool.keep(new_node >= 0)
            self.pool.node[:] = new_node[new_node >= 0]
            self._dead_points = 0
            self._reindex()
        return dropped

    @property
    def nbytes(self) -> int:
        """Bytes held by the map's arrays (their allocated capacity)."""
        return sum(a.nbytes for t in (self.nodes, self.pool) for a in t._data.values())
