/* rocksight's compiled kernels: plain C (no Python.h, no numpy headers), loaded with ctypes.
 *
 * Built at install time as an optional setuptools extension (setup.py); without a compiler the
 * install still succeeds and rocksight takes its numpy / scipy path, which gives the same results
 * (tests/geometry/test_kernels.py compares both). Every kernel here reproduces the floating-point
 * operations of that path in the same order, so their outputs are the same bits:
 *
 * rs_radius_csr   all pairs i < j with |p_i - p_j|^2 <= r^2 (the squared distance summed x, y, z in
 *                 that order, as scipy's cKDTree does), as a CSR upper triangle: rows ascending, each
 *                 row's j ascending (the canonical order neighbors.radius_pairs gives on both paths).
 *                 A hashed voxel grid of cell r: each point looks at its 27 cells.
 * rs_knn_d2       the k smallest squared distances from query points to the cloud (self included),
 *                 ascending: a hashed voxel grid searched in growing shells.
 * rs_moment_sums  (A + I) @ [x, y, z, xx, yy, zz, xy, xz, yz, 1] over the CSR upper triangle U, as
 *                 scipy's csr_matvecs (U @ v), then csc_matvecs (U^T @ v), then + v compute it.
 * rs_pair_sums    bincount(i, v[j]) + bincount(j, v[i]) over the pairs, each bincount in pair order.
 * rs_components   connected components numbered by their smallest point (union-find).
 * rs_seed_rounds  segmentation.seeds.seed_rounds' greedy rounds (its squared distances in its order).
 * rs_label_contacts the distinct pairs of labels with points within r of each other (integers and the
 *                 radius pairs' squared distance only).
 * rs_growth_edges the region-growth criteria (2.12-2.14) on each pair, in float32 as
 *                 segmentation.growing.growth_edges evaluates them.
 * rs_hop          clusters grown a few neighbour hops into allowed unlabelled points (integers only).
 * rs_pair_mask    which pairs have given bits at both ends / at either end (booleans only);
 *                 rs_pair_select those pairs themselves, in their order.
 * rs_pair_cos     |cos| between the normals of chosen pairs, in the numpy path's order of sums.
 * rs_circle_sums, rs_circle_dist  the stump test's circle fit sums and distances (decision._circle's order).
 * rs_normal_moments the per-label sums of n n^T (decision._normal_eigen's bincounts).
 * rs_axis_sq      (n . axis)^2 of each normal against its label's axis (decision._trim_rounds).
 * rs_nearest_label the label of each query's nearest point within a bound, and its squared distance (as
 *                 cKDTree.query(k=1, distance_upper_bound) finds them; a tie between labels is reported).
 *
 * Compiled with -ffp-contract=off (no fused multiply-add: the same roundings as numpy's).
 *
 * Threads (rs_set_threads, default 1; POSIX only): rs_radius_csr splits its cells, rs_knn_d2 and
 * rs_nearest_label their queries, rs_moment_sums its rows and rs_growth_edges and rs_pair_mask their pairs
 * among up to RS_MAX_THREADS threads. Each pair's distance, each query's k
 * distances and each row's sums are computed by one thread exactly as by one (the pairs are put in
 * their canonical order afterwards), so the outputs are the same bits whatever the number of threads.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif
#if !defined(_WIN32)
#include <pthread.h>
#define RS_THREADS 1
#endif

#if defined(_WIN32)
#define RS_EXPORT __declspec(dllexport)
#else
#define RS_EXPORT __attribute__((visibility("default")))
#endif

/* setuptools builds this as an extension module and, on some platforms, exports PyInit_<name>:
 * a symbol of that name keeps the link happy. It is never called (ctypes loads the library). */
RS_EXPORT void *PyInit__native(void) { return 0; }

/* 1: this build's kernels; 0 where float arithmetic is carried in a wider type (FLT_EVAL_METHOD != 0,
 * e.g. x87): their roundings would not be numpy's, so rocksight does not use them. */
RS_EXPORT int rs_version(void) { return FLT_EVAL_METHOD == 0 ? 1 : 0; }

/* This file's CRC-32 in hex, given by setup.py at build time ("" if not given). */
#ifndef RS_SOURCE_HASH
#define RS_SOURCE_HASH ""
#endif
RS_EXPORT const char *rs_source_hash(void) { return RS_SOURCE_HASH; }

/* ------------------------------------------------------------------ threads */

#define RS_MAX_THREADS 8
static int rs_threads = 1;           /* threads a kernel may use */
static int64_t rs_thread_min = 20000; /* below this many points (or queries), one thread */

/* Sets the threads the kernels may use (1 .. RS_MAX_THREADS) and the size under which they use one. */
RS_EXPORT void rs_set_threads(int threads, int64_t min_points) {
    rs_threads = threads < 1 ? 1 : threads > RS_MAX_THREADS ? RS_MAX_THREADS : threads;
    rs_thread_min = min_points < 0 ? 0 : min_points;
}

static int threads_for(int64_t size) {
#ifdef RS_THREADS
    return size < rs_thread_min ? 1 : rs_threads;
#else
    (void)size;
    return 1;
#endif
}

/* Runs work(jobs + t * size) for t < count: t = 0 on this thread, the others on new threads (on this one
 * too when a thread cannot be made). */
static void run_jobs(void *(*work)(void *), char *jobs, size_t size, int count) {
#ifdef RS_THREADS
    pthread_t tid[RS_MAX_THREADS];
    int made[RS_MAX_THREADS] = {0};
    for (int t = 1; t < count; ++t) made[t] = pthread_create(&tid[t], NULL, work, jobs + t * size) == 0;
    work(jobs);
    for (int t = 1; t < count; ++t) {
        if (made[t]) pthread_join(tid[t], NULL);
        else work(jobs + t * size);
    }
#else
    for (int t = 0; t < count; ++t) work(jobs + t * size);
#endif
}

/* ------------------------------------------------------------------ large buffers */

/* malloc; for blocks of 2 MB or more, on 2 MB boundaries with transparent huge pages asked for (Linux, as
 * numpy asks for its large arrays): first touched in far fewer page faults. Freed (and grown) as malloc's. */
static void *big_alloc(size_t size) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    const size_t huge = (size_t)2 << 20;
    if (size >= huge) {
        void *p = NULL;
        size_t whole = (size + huge - 1) / huge * huge;
        if (posix_memalign(&p, huge, whole) != 0) return NULL;
        madvise(p, whole, MADV_HUGEPAGE);
        return p;
    }
#endif
    return malloc(size);
}

/* ------------------------------------------------------------------ hashed voxel grid */

typedef struct {
    int64_t key;  /* cell key (-1: empty slot) */
    int64_t cell; /* cell id */
} Slot;

typedef struct {
    int64_t n_cells;
    int64_t capacity;    /* hash slots, a power of two, at most half full */
    Slot *slots;
    int64_t *cell_start; /* (n_cells + 1) start of each cell's points in `order` */
    int64_t *cell_key;   /* (n_cells) */
    int64_t *order;      /* (n) point indices, grouped by cell, ascending within one (grid_coarsen: fine cells') */
    int64_t *point_cell; /* (n) cell id of each point (not filled by grid_coarsen) */
    int64_t dims[3];
    double lo[3];
    double h, inv_h;
} Grid;

static inline uint64_t mix64(uint64_t x) {
    x ^= x >> 33;
    x *= 0xff51afd7ed558ccdULL;
    x ^= x >> 33;
    x *= 0xc4ceb9fe1a85ec53ULL;
    x ^= x >> 33;
    return x;
}

static inline int64_t grid_find(const Grid *g, int64_t key) {
    uint64_t mask = (uint64_t)g->capacity - 1;
    uint64_t s = mix64((uint64_t)key) & mask;
    for (;;) {
        int64_t k = g->slots[s].key;
        if (k == key) return g->slots[s].cell;
        if (k < 0) return -1;
        s = (s + 1) & mask;
    }
}

/* The cell coordinate of value v along dimension d: floor((v - lo) * inv_h) + 1, computed the same way
 * everywhere (the kNN's box distances use the same fraction); >= 1 for the grid's own points. */
static inline double grid_fraction(const Grid *g, int d, double v) { return (v - g->lo[d]) * g->inv_h; }

/* The number of the grid's points in the cell around p (0: a cell the grid does not hold, or p outside
 * the grid, whose cell coordinates would give another cell's key, or an empty slot's -1). */
static inline int64_t grid_population(const Grid *g, const double *p) {
    int64_t c[3];
    for (int d = 0; d < 3; ++d) {
        double f = floor(grid_fraction(g, d, p[d]));
        if (!(f >= -1.0 && f < (double)(g->dims[d] - 1))) return 0;
        c[d] = (int64_t)f + 1;
    }
    int64_t cell = grid_find(g, c[0] + g->dims[0] * (c[1] + g->dims[1] * c[2]));
    return cell < 0 ? 0 : g->cell_start[cell + 1] - g->cell_start[cell];
}

static void grid_free(Grid *g) {
    free(g->slots);
    free(g->cell_start);
    free(g->point_cell); /* one block with cell_key and order */
    memset(g, 0, sizeof(*g));
}

static int grid_grow(Grid *g) {
    int64_t cap = g->capacity * 2;
    Slot *slots = (Slot *)malloc(sizeof(Slot) * (size_t)cap);
    if (!slots) return 1;
    for (int64_t s = 0; s < cap; ++s) slots[s].key = -1;
    uint64_t mask = (uint64_t)cap - 1;
    for (int64_t c = 0; c < g->n_cells; ++c) {
        uint64_t s = mix64((uint64_t)g->cell_key[c]) & mask;
        while (slots[s].key >= 0) s = (s + 1) & mask;
        slots[s].key = g->cell_key[c];
        slots[s].cell = c;
    }
    free(g->slots);
    g->slots = slots;
    g->capacity = cap;
    return 0;
}

/* An empty grid of cells h over the box bounds (6,) (the points' minimum and maximum per coordinate), room
 * for n points: 0, 1 out of memory, 2 the grid's keys would overflow. */
static int grid_init(Grid *g, int64_t n, double h, const double *bounds) {
    memset(g, 0, sizeof(*g));
    g->h = h;
    g->inv_h = 1.0 / h;
    for (int d = 0; d < 3; ++d) {
        g->lo[d] = bounds[d];
        double cells = floor((bounds[3 + d] - bounds[d]) * g->inv_h) + 3.0;
        if (!(cells < 2e6)) return 2;
        g->dims[d] = (int64_t)cells;
    }
    if ((double)g->dims[0] * (double)g->dims[1] * (double)g->dims[2] >= 4e18) return 2;
    g->capacity = 1024;
    g->slots = (Slot *)malloc(sizeof(Slot) * (size_t)g->capacity);
    const int64_t rows = n ? n : 1;
    g->point_cell = (int64_t *)big_alloc(sizeof(int64_t) * 3 * (size_t)rows); /* point_cell, cell_key, order */
    if (!g->slots || !g->point_cell) return 1;
    g->cell_key = g->point_cell + rows;
    g->order = g->point_cell + 2 * rows;
    for (int64_t s = 0; s < g->capacity; ++s) g->slots[s].key = -1;
    return 0;
}

/* The cell of key, a new one (the next id) if the grid has none yet; -1 out of memory. */
static inline int64_t grid_cell_of(Grid *g, int64_t key) {
    uint64_t mask = (uint64_t)g->capacity - 1;
    uint64_t s = mix64((uint64_t)key) & mask;
    while (g->slots[s].key >= 0 && g->slots[s].key != key) s = (s + 1) & mask;
    if (g->slots[s].key >= 0) return g->slots[s].cell;
    const int64_t cell = g->n_cells++;
    g->slots[s].key = key;
    g->slots[s].cell = cell;
    g->cell_key[cell] = key;
    if (2 * g->n_cells > g->capacity && grid_grow(g)) return -1;
    return cell;
}

/* 0 on success; 1: out of memory; 2: the grid's keys would overflow (the caller falls back).
 * bounds: (6,) the points' minimum and maximum per coordinate. */
static int grid_build(Grid *g, const double *xyz, int64_t n, double h, const double *bounds) {
    int rc = grid_init(g, n, h, bounds);
    if (rc) return rc;
    int64_t last_key = -1, last_cell = -1;
    for (int64_t i = 0; i < n; ++i) {
        const double *p = xyz + 3 * i;
        int64_t cx = (int64_t)grid_fraction(g, 0, p[0]) + 1, cy = (int64_t)grid_fraction(g, 1, p[1]) + 1,
                cz = (int64_t)grid_fraction(g, 2, p[2]) + 1; /* a cast is floor: the fractions are >= 0 */
        int64_t key = cx + g->dims[0] * (cy + g->dims[1] * cz);
        if (key != last_key) { /* scan-ordered clouds: often the previous point's cell */
            last_cell = grid_cell_of(g, key);
            if (last_cell < 0) return 1;
            last_key = key;
        }
        g->point_cell[i] = last_cell;
    }
    const int64_t n_cells = g->n_cells;
    g->cell_start = (int64_t *)calloc((size_t)n_cells + 1, sizeof(int64_t));
    if (!g->cell_start) return 1;
    for (int64_t i = 0; i < n; ++i) g->cell_start[g->point_cell[i] + 1]++;
    for (int64_t c = 0; c < n_cells; ++c) g->cell_start[c + 1] += g->cell_start[c];
    int64_t *fill = (int64_t *)malloc(sizeof(int64_t) * (n_cells ? n_cells : 1));
    if (!fill) return 1;
    memcpy(fill, g->cell_start, sizeof(int64_t) * n_cells);
    for (int64_t i = 0; i < n; ++i) g->order[fill[g->point_cell[i]]++] = i; /* ascending within a cell */
    free(fill);
    return 0;
}

/* g: the grid of 4x coarser cells over the points of `fine` (the same corner lo; h 4x fine's), built from
 * fine's cells, not its points: each fine cell's points join the coarse cell holding it (its coordinates
 * over 4, exactly the coarse cell of each of its points: (v - lo) / (4 h) is (v - lo) / h over 4 in floating
 * point too, a power of two), in fine's order; point_cell is not filled. 0, 1 out of memory, 2 overflow. */
static int grid_coarsen(Grid *g, const Grid *fine, int64_t n, const double *bounds) {
    int rc = grid_init(g, n, fine->h * 4.0, bounds);
    if (rc) return rc;
    const int64_t nf = fine->n_cells;
    int64_t *of = (int64_t *)malloc(sizeof(int64_t) * (size_t)(nf ? nf : 1)); /* the coarse cell of each fine one */
    if (!of) return 1;
    const int64_t f0 = fine->dims[0], f1 = fine->dims[1];
    for (int64_t c = 0; c < nf; ++c) {
        int64_t key = fine->cell_key[c];
        int64_t cx = key % f0, cy = (key / f0) % f1, cz = key / (f0 * f1); /* fine's coordinates, >= 1 */
        key = ((cx - 1) / 4 + 1) + g->dims[0] * (((cy - 1) / 4 + 1) + g->dims[1] * ((cz - 1) / 4 + 1));
        of[c] = grid_cell_of(g, key);
        if (of[c] < 0) { free(of); return 1; }
    }
    g->cell_start = (int64_t *)calloc((size_t)g->n_cells + 1, sizeof(int64_t));
    int64_t *fill = (int64_t *)malloc(sizeof(int64_t) * (size_t)(g->n_cells ? g->n_cells : 1));
    if (!g->cell_start || !fill) { free(of); free(fill); return 1; }
    for (int64_t c = 0; c < nf; ++c) g->cell_start[of[c] + 1] += fine->cell_start[c + 1] - fine->cell_start[c];
    for (int64_t c = 0; c < g->n_cells; ++c) g->cell_start[c + 1] += g->cell_start[c];
    memcpy(fill, g->cell_start, sizeof(int64_t) * (size_t)g->n_cells);
    for (int64_t c = 0; c < nf; ++c) {
        const int64_t a0 = fine->cell_start[c], count = fine->cell_start[c + 1] - a0;
        memcpy(g->order + fill[of[c]], fine->order + a0, sizeof(int64_t) * (size_t)count);
        fill[of[c]] += count;
    }
    free(fill);
    free(of);
    return 0;
}

static void point_bounds(const double *xyz, int64_t n, double *bounds) {
    for (int d = 0; d < 3; ++d) bounds[d] = bounds[3 + d] = n ? xyz[d] : 0.0;
    for (int64_t i = 1; i < n; ++i)
        for (int d = 0; d < 3; ++d) {
            double v = xyz[3 * i + d];
            if (v < bounds[d]) bounds[d] = v;
            if (v > bounds[3 + d]) bounds[3 + d] = v;
        }
}

static inline double sq_dist(const double *a, const double *b) {
    /* scipy's sqeuclidean_distance_double for 3 coordinates: ((0 + dx^2) + dy^2) + dz^2 */
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    double s = dx * dx;
    s += dy * dy;
    s += dz * dz;
    return s;
}

/* Software prefetch of what a loop over pairs will read RS_AHEAD pairs later (their ends' rows lie at
 * random in memory); it changes no result. */
#define RS_AHEAD 24
#if defined(__GNUC__)
#define RS_PREFETCH(p) __builtin_prefetch(p)
#define RS_PREFETCH_W(p) __builtin_prefetch(p, 1)
#else
#define RS_PREFETCH(p) ((void)0)
#define RS_PREFETCH_W(p) ((void)0)
#endif

/* ------------------------------------------------------------------ radius pairs */

typedef struct {
    const Grid *g;
    const double *sx;     /* coordinates in cell order */
    const int64_t *by_key; /* the cell ids in ascending key order */
    const int64_t *skey;   /* their keys */
    double r2;
    int64_t c0, c1;   /* the cells searched: by_key[c0, c1) */
    int32_t *lo_of, *hi_of;
    int64_t m, cap;
    int oom;
} RadiusJob;

/* The pairs within r of the cells by_key[c0, c1) and their 13 neighbours at a lexicographically positive
 * offset (each pair of neighbouring cells searched once), as (lo, hi), in the order found. The cells are
 * visited in key order, so the neighbours in each of the 4 rows of cells above (dy = 1, or dz = 1) are
 * found by pointers that only move forward through the sorted keys (no hash lookups). */
static void *radius_cells(void *arg) {
    RadiusJob *job = (RadiusJob *)arg;
    const Grid *g = job->g;
    const double *sx = job->sx;
    const int64_t *by_key = job->by_key, *skey = job->skey;
    const int64_t nc = g->n_cells, d0 = g->dims[0], d01 = g->dims[0] * g->dims[1];
    const int64_t row_off[4] = {d0, d01 - d0, d01, d01 + d0}; /* (dy, dz) = (1, 0), (-1, 1), (0, 1), (1, 1) */
    const double r2 = job->r2;
    int64_t cap = job->cap, m = 0, ptr[4];
    int32_t *lo_of = (int32_t *)big_alloc(sizeof(int32_t) * cap);
    int32_t *hi_of = (int32_t *)big_alloc(sizeof(int32_t) * cap);
    if (!lo_of || !hi_of) goto oom;
    for (int w = 0; w < 4; ++w) { /* the first sorted key >= the first cell's row start (binary search) */
        int64_t lo = 0, hi = nc, want = job->c0 < job->c1 ? skey[job->c0] + row_off[w] - 1 : 0;
        while (lo < hi) {
            int64_t mid = lo + (hi - lo) / 2;
            if (skey[mid] < want) lo = mid + 1; else hi = mid;
        }
        ptr[w] = lo;
    }
    for (int64_t u = job->c0; u < job->c1; ++u) {
        const int64_t c = by_key[u], key = skey[u];
        const int64_t a0 = g->cell_start[c], a1 = g->cell_start[c + 1];
        int64_t others[14], n_other = 0;
        others[n_other++] = c;                                             /* itself */
        if (u + 1 < nc && skey[u + 1] == key + 1) others[n_other++] = by_key[u + 1]; /* dx = 1 */
        for (int w = 0; w < 4; ++w) {
            const int64_t base = key + row_off[w];
            int64_t v = ptr[w];
            while (v < nc && skey[v] < base - 1) ++v;
            ptr[w] = v;
            for (; v < nc && skey[v] <= base + 1; ++v) others[n_other++] = by_key[v]; /* dx = -1, 0, 1 */
        }
        for (int64_t o = 0; o < n_other; ++o) {
            const int64_t other = others[o];
            const int self = o == 0;
            int64_t b0 = g->cell_start[other], b1 = g->cell_start[other + 1];
            int64_t most = (a1 - a0) * (b1 - b0); /* room for every candidate: written without a branch */
            if (m + most > cap) {
                while (m + most > cap) cap *= 2;
                int32_t *l2 = (int32_t *)realloc(lo_of, sizeof(int32_t) * cap);
                if (l2) lo_of = l2;
                int32_t *h2 = (int32_t *)realloc(hi_of, sizeof(int32_t) * cap);
                if (h2) hi_of = h2;
                if (!l2 || !h2) goto oom;
            }
            for (int64_t a = a0; a < a1; ++a) {
                const double px = sx[3 * a], py = sx[3 * a + 1], pz = sx[3 * a + 2];
                const int32_t ia = (int32_t)g->order[a];
                for (int64_t b = (self ? a + 1 : b0); b < b1; ++b) {
                    /* as sq_dist: ((0 + dx^2) + dy^2) + dz^2 */
                    double dx = px - sx[3 * b], dy = py - sx[3 * b + 1], dz = pz - sx[3 * b + 2];
                    double d2 = dx * dx;
                    d2 += dy * dy;
                    d2 += dz * dz;
                    int32_t ib = (int32_t)g->order[b];
                    lo_of[m] = ia < ib ? ia : ib;
                    hi_of[m] = ia < ib ? ib : ia;
                    m += (d2 <= r2);
                }
            }
        }
    }
    job->lo_of = lo_of;
    job->hi_of = hi_of;
    job->m = m;
    return NULL;
oom:
    free(lo_of);
    free(hi_of);
    job->lo_of = job->hi_of = NULL;
    job->oom = 1;
    return NULL;
}

/* key (n,) sorted ascending and id (n,) moved with it: an LSD radix sort, 16 bits a pass, stable (equal keys
 * keep their order), as many passes as the largest key needs. 0, or 1 out of memory (both then untouched). */
static int radix_sort_pairs(uint64_t *key, int64_t *id, int64_t n) {
    uint64_t *tmp_key = (uint64_t *)malloc(sizeof(uint64_t) * (size_t)(n ? n : 1));
    int64_t *tmp_id = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n ? n : 1));
    int64_t *count = (int64_t *)malloc(sizeof(int64_t) * 65537);
    int rc = 0;
    if (!tmp_key || !tmp_id || !count) {
        rc = 1;
        goto done;
    }
    uint64_t top = 0;
    for (int64_t a = 0; a < n; ++a)
        if (key[a] > top) top = key[a];
    for (int shift = 0; shift < 64 && (top >> shift) > 0; shift += 16) {
        memset(count, 0, sizeof(int64_t) * 65537);
        for (int64_t a = 0; a < n; ++a) count[((key[a] >> shift) & 0xffff) + 1]++;
        for (int b = 0; b < 65536; ++b) count[b + 1] += count[b];
        for (int64_t a = 0; a < n; ++a) {
            int64_t at = count[(key[a] >> shift) & 0xffff]++;
            tmp_key[at] = key[a];
            tmp_id[at] = id[a];
        }
        memcpy(key, tmp_key, sizeof(uint64_t) * (size_t)n);
        memcpy(id, tmp_id, sizeof(int64_t) * (size_t)n);
    }
done:
    free(tmp_key);
    free(tmp_id);
    free(count);
    return rc;
}

/* by_key (n_cells): the cell ids in ascending key order; skey: their keys (the keys are >= 0). */
static int sort_cells_by_key(const Grid *g, int64_t *by_key, int64_t *skey) {
    for (int64_t c = 0; c < g->n_cells; ++c) {
        by_key[c] = c;
        skey[c] = g->cell_key[c];
    }
    return radix_sort_pairs((uint64_t *)skey, by_key, g->n_cells);
}

/* Returns the number of pairs (>= 0), or -1 out of memory, -2 grid overflow (use the other path).
 * indptr: (n + 1) int64, written. *out_indices: malloc'd int32 (free with rs_free).
 *
 * Each pair of neighbouring cells is searched once (radius_cells), on coordinates copied in cell order,
 * the cells split among the threads in runs of about equal point counts; the pairs found are then put in
 * the canonical order by two stable counting sorts (by j, then by i), whatever order they were found in. */
RS_EXPORT int64_t rs_radius_csr(const double *xyz, int64_t n, double r, int64_t *indptr, int32_t **out_indices) {
    *out_indices = NULL;
    memset(indptr, 0, sizeof(int64_t) * (size_t)(n + 1));
    if (n <= 0) return 0;
    Grid g;
    double h = r * (1.0 + 1e-6), bounds[6]; /* a pair within r is at most one cell apart whatever the rounding */
    point_bounds(xyz, n, bounds);
    int rc = grid_build(&g, xyz, n, h, bounds);
    if (rc) {
        grid_free(&g);
        return rc == 1 ? -1 : -2;
    }
    RadiusJob jobs[RS_MAX_THREADS];
    int count = threads_for(n), oom = 0;
    if (count > g.n_cells) count = (int)g.n_cells;
    int64_t m = 0;
    int32_t *tmp = NULL, *out = NULL;
    int64_t *fill = NULL;
    memset(jobs, 0, sizeof(jobs));
    double *sx = (double *)malloc(sizeof(double) * 3 * (size_t)n);
    int64_t *by_key = (int64_t *)malloc(sizeof(int64_t) * (size_t)g.n_cells);
    int64_t *skey = (int64_t *)malloc(sizeof(int64_t) * (size_t)g.n_cells);
    if (!sx || !by_key || !skey || sort_cells_by_key(&g, by_key, skey)) goto oom;
    for (int64_t s = 0; s < n; ++s) memcpy(sx + 3 * s, xyz + 3 * g.order[s], sizeof(double) * 3);
    int64_t u = 0, done = 0;
    for (int t = 0; t < count; ++t) { /* by_key[c0, c1): the points up to (t + 1) n / count */
        RadiusJob *job = &jobs[t];
        job->g = &g;
        job->sx = sx;
        job->by_key = by_key;
        job->skey = skey;
        job->r2 = r * r;
        job->c0 = u;
        int64_t until = t == count - 1 ? n : (t + 1) * n / count, first = done;
        while (u < g.n_cells && done < until) {
            done += g.cell_start[by_key[u] + 1] - g.cell_start[by_key[u]];
            ++u;
        }
        job->c1 = t == count - 1 ? g.n_cells : u;
        /* pages never written cost nothing: room for ~48 neighbours of each point */
        job->cap = 24 * (done - first) + 16;
    }
    run_jobs(radius_cells, (char *)jobs, sizeof(RadiusJob), count);
    for (int t = 0; t < count; ++t) {
        oom |= jobs[t].oom;
        m += jobs[t].m;
    }
    free(sx);
    free(by_key);
    free(skey);
    sx = NULL;
    by_key = skey = NULL;
    if (oom) goto oom;
    /* by j: the i of each pair into j's bucket (counts in indptr's storage, borrowed) */
    tmp = (int32_t *)big_alloc(sizeof(int32_t) * (m ? m : 1));
    out = (int32_t *)big_alloc(sizeof(int32_t) * (m ? m : 1));
    fill = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n + 1));
    if (!tmp || !out || !fill) goto oom;
    memset(fill, 0, sizeof(int64_t) * (size_t)(n + 1));
    for (int t = 0; t < count; ++t) {
        const int32_t *hi_of = jobs[t].hi_of, *lo_of = jobs[t].lo_of;
        const int64_t mt = jobs[t].m;
        for (int64_t e = 0; e < mt; ++e) {
            if (e + RS_AHEAD < mt) {
                RS_PREFETCH_W(fill + hi_of[e + RS_AHEAD] + 1);
                RS_PREFETCH_W(indptr + lo_of[e + RS_AHEAD] + 1);
            }
            fill[hi_of[e] + 1]++;
            indptr[lo_of[e] + 1]++;
        }
    }
    for (int64_t i = 0; i < n; ++i) {
        fill[i + 1] += fill[i];
        indptr[i + 1] += indptr[i];
    }
    {
        int64_t *pos = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n + 1));
        if (!pos) goto oom;
        memcpy(pos, fill, sizeof(int64_t) * (size_t)(n + 1));
        for (int t = 0; t < count; ++t) {
            const int32_t *hi_of = jobs[t].hi_of, *lo_of = jobs[t].lo_of;
            const int64_t mt = jobs[t].m;
            for (int64_t e = 0; e < mt; ++e) {
                if (e + 2 * RS_AHEAD < mt) RS_PREFETCH(pos + hi_of[e + 2 * RS_AHEAD]);
                if (e + RS_AHEAD < mt) RS_PREFETCH_W(tmp + pos[hi_of[e + RS_AHEAD]]);
                tmp[pos[hi_of[e]]++] = lo_of[e];
            }
            free(jobs[t].hi_of);
            free(jobs[t].lo_of);
            jobs[t].hi_of = jobs[t].lo_of = NULL;
        }
        /* then by i, stably: walking j ascending puts each row's j in ascending order */
        memcpy(pos, indptr, sizeof(int64_t) * (size_t)(n + 1));
        for (int64_t j = 0; j < n; ++j)
            for (int64_t e = fill[j]; e < fill[j + 1]; ++e) {
                if (e + 2 * RS_AHEAD < m) RS_PREFETCH(pos + tmp[e + 2 * RS_AHEAD]);
                if (e + RS_AHEAD < m) RS_PREFETCH_W(out + pos[tmp[e + RS_AHEAD]]);
                out[pos[tmp[e]]++] = (int32_t)j;
            }
        free(pos);
    }
    free(tmp);
    free(fill);
    grid_free(&g);
    *out_indices = out;
    return m;
oom:
    free(sx);
    free(by_key);
    free(skey);
    for (int t = 0; t < RS_MAX_THREADS; ++t) {
        free(jobs[t].lo_of);
        free(jobs[t].hi_of);
    }
    free(tmp);
    free(out);
    free(fill);
    grid_free(&g);
    return -1;
}

RS_EXPORT void rs_free(void *p) { free(p); }

/* Copies the CSR's column indices into `j` and writes each pair's row into `i` (both (m,) int32). */
RS_EXPORT void rs_csr_rows(const int64_t *indptr, int64_t n, const int32_t *indices, int32_t *i, int32_t *j) {
    for (int64_t r = 0; r < n; ++r)
        for (int64_t s = indptr[r]; s < indptr[r + 1]; ++s) i[s] = (int32_t)r;
    memcpy(j, indices, sizeof(int32_t) * (size_t)indptr[n]);
}

/* ------------------------------------------------------------------ labels in contact */

/* The distinct label pairs (a, b), a < b, with a point of label a and one of label b within r (labels (n,)
 * int32 in [0, k); |p - q|^2 <= r^2 summed x, y, z as rs_radius_csr sums it): into out (room for cap pairs,
 * a at 2 e, b at 2 e + 1), in no particular order. A grid of cell r, each pair of neighbouring cells searched
 * once; a pair of labels already found is not measured again (a k x k bit table). Returns the number of
 * pairs, -1 out of memory, -2 grid overflow, -3 more than cap. */
RS_EXPORT int64_t rs_label_contacts(const double *xyz, int64_t n, const int32_t *labels, int64_t k, double r,
                                    int32_t *out, int64_t cap) {
    if (n <= 0 || k <= 1) return 0;
    uint8_t *seen = (uint8_t *)calloc((size_t)((k * k + 7) / 8), 1);
    if (!seen) return -1;
    Grid g;
    double bounds[6];
    point_bounds(xyz, n, bounds);
    int rc = grid_build(&g, xyz, n, r * (1.0 + 1e-6), bounds); /* a pair within r is at most one cell apart */
    if (rc) {
        grid_free(&g);
        free(seen);
        return rc == 1 ? -1 : -2;
    }
    const double r2 = r * r;
    const int64_t d0 = g.dims[0], d01 = g.dims[0] * g.dims[1];
    int64_t found = 0;
    for (int64_t c = 0; c < g.n_cells && found >= 0; ++c) {
        const int64_t key = g.cell_key[c];
        for (int64_t o = 0; o < 14 && found >= 0; ++o) { /* itself and the 13 neighbours at a positive offset */
            int64_t other = c;
            if (o > 0) {
                int64_t t = o - 1 + 14; /* 14..26: the offsets (dz, dy, dx) after (0, 0, 0) in raster order */
                int64_t dz = t / 9 - 1, dy = (t / 3) % 3 - 1, dx = t % 3 - 1;
                other = grid_find(&g, key + dx + d0 * dy + d01 * dz);
                if (other < 0) continue;
            }
            for (int64_t a = g.cell_start[c]; a < g.cell_start[c + 1] && found >= 0; ++a) {
                const int64_t ia = g.order[a];
                const int32_t la = labels[ia];
                for (int64_t b = o == 0 ? a + 1 : g.cell_start[other]; b < g.cell_start[other + 1]; ++b) {
                    const int64_t ib = g.order[b];
                    const int32_t lb = labels[ib];
                    if (la == lb) continue;
                    const int64_t lo = la < lb ? la : lb, hi = la < lb ? lb : la, bit = lo * k + hi;
                    if (seen[bit >> 3] & (1u << (bit & 7))) continue;
                    if (!(sq_dist(xyz + 3 * ia, xyz + 3 * ib) <= r2)) continue;
                    seen[bit >> 3] |= (uint8_t)(1u << (bit & 7));
                    if (found == cap) { found = -3; break; }
                    out[2 * found] = (int32_t)lo;
                    out[2 * found + 1] = (int32_t)hi;
                    ++found;
                }
            }
        }
    }
    grid_free(&g);
    free(seen);
    return found;
}

/* ------------------------------------------------------------------ seed rounds */

/* segmentation.seeds.seed_rounds over the candidates cand (m,) (point indices, best first) and their growth
 * components comp (m,) in [0, n_comp): each round scans the candidates left, in order, and takes each one at
 * least sep2 (squared) from the round's seeds taken so far (((dx^2 + dy^2) + dz^2), the numpy path's order)
 * and in a component none of them is in, up to k; then every candidate of their components is used up.
 * rounds 0: until none is left. seeds (m,) receives the seeds in the order taken; returns their number and
 * the rounds run in *done, or -1 out of memory. */
RS_EXPORT int64_t rs_seed_rounds(const double *xyz, const int64_t *cand, const int64_t *comp, int64_t m,
                                 int64_t n_comp, int64_t k, double sep2, int64_t rounds, int64_t *seeds,
                                 int64_t *done) {
    *done = 0;
    if (m <= 0 || k <= 0) return 0;
    uint8_t *alive = (uint8_t *)malloc((size_t)m);
    int64_t *start = (int64_t *)calloc((size_t)n_comp + 1, sizeof(int64_t));
    int64_t *member = (int64_t *)malloc(sizeof(int64_t) * (size_t)m); /* the candidates by component */
    int64_t *chosen = (int64_t *)malloc(sizeof(int64_t) * (size_t)k);
    if (!alive || !start || !member || !chosen) {
        free(alive); free(start); free(member); free(chosen);
        return -1;
    }
    memset(alive, 1, (size_t)m);
    for (int64_t u = 0; u < m; ++u) start[comp[u] + 1]++;
    for (int64_t c = 0; c < n_comp; ++c) start[c + 1] += start[c];
    for (int64_t u = 0; u < m; ++u) member[start[comp[u]]++] = u; /* start[c] now the end of c's run */
    int64_t n_seeds = 0, head = 0, run = 0;
    while (rounds == 0 || run < rounds) {
        while (head < m && !alive[head]) ++head;
        if (head >= m) break;
        int64_t n_chosen = 0;
        for (int64_t u = head; u < m && n_chosen < k; ++u) {
            if (!alive[u]) continue;
            const double *p = xyz + 3 * cand[u];
            int ok = 1;
            for (int64_t c = 0; c < n_chosen && ok; ++c) {
                const int64_t w = chosen[c];
                const double *q = xyz + 3 * cand[w];
                double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
                double d2 = dx * dx + dy * dy;
                d2 += dz * dz;
                ok = d2 >= sep2 && comp[u] != comp[w];
            }
            if (ok) chosen[n_chosen++] = u;
        }
        for (int64_t c = 0; c < n_chosen; ++c) seeds[n_seeds++] = cand[chosen[c]];
        for (int64_t c = 0; c < n_chosen; ++c) { /* the seeds' components used up */
            const int64_t g = comp[chosen[c]], end = start[g], begin = g ? start[g - 1] : 0;
            for (int64_t e = begin; e < end; ++e) alive[member[e]] = 0;
        }
        ++run;
    }
    *done = run;
    free(alive); free(start); free(member); free(chosen);
    return n_seeds;
}

/* ------------------------------------------------------------------ k nearest (distances only) */

/* knn_in_grid's buffer of candidates: room for RS_CAP x k, cut to its k smallest when asked for a bound once it
 * holds RS_CUT x k (measured: 2-6 x k between cuts, 4-16 x k room, alike within 10 %) */
#define RS_CAP 8
#define RS_CUT 2

/* NAME(a, n, k): puts the k-th smallest of a[0, n) (of TYPE) at k, smaller or equal before, larger or equal after
 * (Hoare partitions round a median of three). One body for the k-NN's distances and the quantiles' keys. */
#define RS_DEFINE_SELECT(NAME, TYPE)                                                                              \
    static void NAME(TYPE *a, int64_t n, int64_t k) {                                                            \
        int64_t lo = 0, hi = n;                                                                                  \
        while (hi - lo > 1) {                                                                                    \
            int64_t mid = lo + (hi - lo) / 2;                                                                    \
            TYPE x0 = a[lo], x1 = a[mid], x2 = a[hi - 1];                                                        \
            TYPE pivot = x0 < x1 ? (x1 < x2 ? x1 : (x0 < x2 ? x2 : x0)) : (x0 < x2 ? x0 : (x1 < x2 ? x2 : x1));  \
            int64_t i = lo, j = hi - 1;                                                                          \
            while (i <= j) {                                                                                     \
                while (a[i] < pivot) ++i;                                                                        \
                while (a[j] > pivot) --j;                                                                        \
                if (i <= j) {                                                                                    \
                    TYPE t = a[i];                                                                               \
                    a[i] = a[j];                                                                                 \
                    a[j] = t;                                                                                    \
                    ++i;                                                                                         \
                    --j;                                                                                         \
                }                                                                                                \
            }                                                                                                    \
            if (k <= j) hi = j + 1;                                                                              \
            else if (k >= i) lo = i;                                                                             \
            else return;                                                                                         \
        }                                                                                                        \
    }

RS_DEFINE_SELECT(select_d, double)
RS_DEFINE_SELECT(select_u64, uint64_t)

/* The k smallest of a stream of values: a buffer (room for cap >= 2k) that takes every value below thr and,
 * when cut, keeps its k smallest (by selection) with thr their largest. thr is inf until the first cut, and
 * above the k-th smallest seen between cuts (never below it): a bound to skip by, exact after a cut. The same
 * k values (a multiset) whatever the order they come in. */
typedef struct {
    double *v;
    int64_t n, k, cap;
    double thr;
} Smallest;

static inline void smallest_cut(Smallest *s) {
    if (s->n < s->k) return;
    if (s->n > s->k) select_d(s->v, s->n, s->k - 1); /* v[k - 1] the k-th, v[0, k - 1) not above it */
    else { /* n == k: their largest to v[k - 1] */
        int64_t m = 0;
        for (int64_t u = 1; u < s->k; ++u)
            if (s->v[u] > s->v[m]) m = u;
        double t = s->v[m];
        s->v[m] = s->v[s->k - 1];
        s->v[s->k - 1] = t;
    }
    s->n = s->k;
    s->thr = s->v[s->k - 1];
}

static inline void smallest_push(Smallest *s, double x) {
    if (!(x < s->thr)) return;
    s->v[s->n++] = x;
    if (s->n == s->cap) smallest_cut(s);
}

/* A bound on the k-th smallest value seen, made exact (a cut) once k are held and first asked, and again
 * whenever the buffer has filled past 2k since: inf while fewer than k are held. */
static inline double smallest_bound(Smallest *s) {
    if (s->n >= s->k && (s->thr == INFINITY || s->n >= RS_CUT * s->k)) smallest_cut(s);
    return s->thr;
}

/* Every point of the grid's cell with key `key` (none where the grid holds no such cell) into s, by its squared
 * distance from p; the coordinates copied in the grid's order (read in sequence) where there is a copy (sx). */
static inline void smallest_push_cell(Smallest *s, const Grid *g, const double *xyz, const double *sx,
                                      const double *p, int64_t key) {
    int64_t cell = grid_find(g, key);
    if (cell < 0) return;
    for (int64_t e = g->cell_start[cell]; e < g->cell_start[cell + 1]; ++e)
        smallest_push(s, sq_dist(p, sx ? sx + 3 * e : xyz + 3 * g->order[e]));
}

/* The k smallest squared distances from p to the points of grid g (into best[0, k), best[0] the largest;
 * best has room for RS_CAP x k), searched in shells of growing Chebyshev distance up to max_shell (-1: no limit). A
 * cell whose box is farther than a bound on the k-th distance found so far is skipped; the search stops
 * when the next shell is farther than the k-th. Returns 1 when done, 0 when max_shell was reached first. */
static int knn_in_grid(const Grid *g, const double *xyz, const double *sx, const double *p, int64_t k,
                       int64_t max_shell, double *best) {
    /* box distances are compared with a margin, (h / 1000)^2, far above their rounding (the cell
     * fractions' relative error, ~1e-16, times coordinates up to ~1e9 cells from the grid's corner) */
    const double h = g->h, margin = 1e-6 * h * h;
    Smallest top = {best, 0, k, RS_CAP * k, INFINITY};
    int64_t c[3];
    double off[3]; /* the query's place in its cell, in cells: [0, 1) */
    for (int d = 0; d < 3; ++d) {
        double f = grid_fraction(g, d, p[d]), fl = floor(f);
        c[d] = (int64_t)fl + 1;
        off[d] = f - fl;
    }
    int64_t span = 0; /* the shells that cover the grid (a query may lie outside it) */
    for (int d = 0; d < 3; ++d) {
        int64_t e = c[d] > g->dims[d] - 1 - c[d] ? c[d] : g->dims[d] - 1 - c[d];
        if (e > span) span = e;
    }
    for (int64_t L = 0;; ++L) {
        if (max_shell >= 0 && L > max_shell) return 0;
        if (L == 1) {
            /* the first shell's 26 cells nearest box first: the bound shrinks soonest, and once a box is
             * farther than it so are all after it */
            double gd[26];
            int64_t key[26];
            int m = 0;
            for (int64_t dz = -1; dz <= 1; ++dz)
                for (int64_t dy = -1; dy <= 1; ++dy)
                    for (int64_t dx = -1; dx <= 1; ++dx) {
                        int64_t x = c[0] + dx, y = c[1] + dy, z = c[2] + dz;
                        if ((dx | dy | dz) == 0 || x < 0 || x >= g->dims[0] || y < 0 || y >= g->dims[1] || z < 0 ||
                            z >= g->dims[2])
                            continue;
                        double gx = dx < 0 ? off[0] : dx > 0 ? 1.0 - off[0] : 0.0;
                        double gy = dy < 0 ? off[1] : dy > 0 ? 1.0 - off[1] : 0.0;
                        double gz = dz < 0 ? off[2] : dz > 0 ? 1.0 - off[2] : 0.0;
                        double v = gx * gx + gy * gy + gz * gz;
                        int w = m++;
                        while (w > 0 && gd[w - 1] > v) { gd[w] = gd[w - 1]; key[w] = key[w - 1]; --w; }
                        gd[w] = v;
                        key[w] = x + g->dims[0] * (y + g->dims[1] * z);
                    }
            for (int u = 0; u < m && gd[u] * h * h <= smallest_bound(&top) + margin; ++u)
                smallest_push_cell(&top, g, xyz, sx, p, key[u]);
        } else
            for (int64_t z = c[2] - L; z <= c[2] + L; ++z) {
                if (z < 0 || z >= g->dims[2]) continue;
                double gz = z < c[2] ? (double)(c[2] - z - 1) + off[2] : z > c[2] ? (double)(z - c[2]) - off[2] : 0.0;
                for (int64_t y = c[1] - L; y <= c[1] + L; ++y) {
                    if (y < 0 || y >= g->dims[1]) continue;
                    double gy = y < c[1] ? (double)(c[1] - y - 1) + off[1] : y > c[1] ? (double)(y - c[1]) - off[1] : 0.0;
                    int edge = (z == c[2] - L || z == c[2] + L || y == c[1] - L || y == c[1] + L);
                    int64_t step = edge ? 1 : 2 * L; /* inside the shell's faces: only its two x ends */
                    for (int64_t x = c[0] - L; x <= c[0] + L; x += step) {
                        if (x < 0 || x >= g->dims[0]) continue;
                        /* the cell's box farther than the bound: skip it */
                        double gx = x < c[0] ? (double)(c[0] - x - 1) + off[0] : x > c[0] ? (double)(x - c[0]) - off[0] : 0.0;
                        if ((gx * gx + gy * gy + gz * gz) * h * h > smallest_bound(&top) + margin) continue;
                        smallest_push_cell(&top, g, xyz, sx, p, x + g->dims[0] * (y + g->dims[1] * z));
                    }
                }
            }
        /* anything outside the searched block is farther than L cells (less a rounding margin) */
        double reach = ((double)L - 1e-3) * h;
        smallest_cut(&top); /* the k-th exactly (once k are held) */
        if (top.n == k && reach > 0 && top.thr <= reach * reach) break;
        if (L >= span) break; /* searched every cell (all the points: k held) */
    }
    /* the k-th (the largest kept) first, as a max-heap has it */
    double t = best[0];
    best[0] = best[k - 1];
    best[k - 1] = t;
    return 1;
}

#define RS_LEVELS 8

typedef struct {
    Grid *g;           /* RS_LEVELS grids: [0] shared (read only), the coarser ones this job's own */
    const double *xyz, *query;
    const double *sx;           /* the points' coordinates in the order of grid [0] */
    int64_t n, k, head, a0, a1; /* the queries [a0, a1); head: see rs_knn_d2 (0, or 0 < head < k) */
    const double *bounds;
    double *d2;
    int rc;
} KnnJob;

/* The k smallest squared distances of the queries [a0, a1) into d2: all k ascending, or (0 < head < k) the head
 * smallest ascending and then the k-th. */
static void *knn_queries(void *arg) {
    KnnJob *job = (KnnJob *)arg;
    Grid *g = job->g;
    const int64_t k = job->k, head = job->head;
    int rc = 0, levels = 1;
    double *best = (double *)malloc(sizeof(double) * RS_CAP * (size_t)k); /* knn_in_grid's buffer */
    if (!best) rc = 1;
    for (int64_t a = job->a0; a < job->a1 && !rc; ++a) {
        const double *p = job->query + 3 * a;
        /* start in the finest grid whose cell around p holds k / 4 points or more (sparse parts: coarser) */
        for (int level = 0;; ++level) {
            if (level == levels) {
                rc = grid_coarsen(&g[level], &g[level - 1], job->n, job->bounds);
                if (rc) break;
                levels = level + 1;
            }
            const Grid *G = &g[level];
            int top = level == RS_LEVELS - 1 || G->n_cells == 1;
            if (!top && 4 * grid_population(G, p) < k) continue;
            if (knn_in_grid(G, job->xyz, level ? NULL : job->sx, p, k, top ? -1 : 2, best)) break;
        }
        if (head) { /* the head smallest, ascending, then the k-th: the max-heap's top */
            double *row = job->d2 + (head + 1) * a;
            int64_t filled = 0;
            for (int64_t u = 0; u < k; ++u) { /* insertion into row[0, head) of each value smaller than its last */
                double v = best[u];
                if (filled == head && !(v < row[head - 1])) continue;
                int64_t w = filled < head ? filled++ : head - 1;
                while (w > 0 && row[w - 1] > v) { row[w] = row[w - 1]; --w; }
                row[w] = v;
            }
            row[head] = best[0];
            continue;
        }
        for (int64_t u = 1; u < k; ++u) { /* ascending (insertion sort: k is small) */
            double v = best[u];
            int64_t w = u;
            while (w > 0 && best[w - 1] > v) { best[w] = best[w - 1]; --w; }
            best[w] = v;
        }
        memcpy(job->d2 + k * a, best, sizeof(double) * (size_t)k);
    }
    free(best);
    job->rc = rc;
    return NULL;
}

/* For each of the q query points, the k smallest squared distances to the n points (ascending) into
 * d2 (q, k); with 0 < head < k only the head smallest (ascending) and then the k-th, (q, head + 1): the same
 * values, without sorting the rest (the scale estimates read no other column). k <= n. h: a first guess of the cell size (the answer does not depend on it: the grid is
 * rebuilt once so that a query's cell holds about k points). Grids of 4x, 16x, ... coarser cells are
 * built when first needed: a query starts in the finest grid whose cell around it holds k / 4 points,
 * and one not done within 2 shells there (an isolated point) is searched again in the next coarser one.
 * Returns 0, -1 out of memory, -2 grid overflow. */
RS_EXPORT int rs_knn_d2(const double *xyz, int64_t n, const double *query, int64_t q, int64_t k, double h,
                        int64_t head, double *d2) {
    if (k <= 0 || q <= 0) return 0;
    Grid g[RS_LEVELS];
    memset(g, 0, sizeof(g));
    double bounds[6];
    point_bounds(xyz, n, bounds);
    int rc = grid_build(&g[0], xyz, n, h, bounds);
    if (!rc && g[0].n_cells > 1) { /* the population of the queries' cells (a sample): resize the cells once */
        int64_t sample = q < 512 ? q : 512, *pop = (int64_t *)malloc(sizeof(int64_t) * sample);
        if (!pop) rc = 1;
        else {
            for (int64_t a = 0; a < sample; ++a) pop[a] = grid_population(&g[0], query + 3 * (a * q / sample));
            for (int64_t a = 1; a < sample; ++a) { /* insertion sort of a small sample, for its median */
                int64_t v = pop[a], w = a;
                while (w > 0 && pop[w - 1] > v) { pop[w] = pop[w - 1]; --w; }
                pop[w] = v;
            }
            double median = (double)pop[sample / 2], target = (double)k + 1.0;
            free(pop);
            double scale = sqrt(target / (median > 1.0 ? median : 1.0)); /* a surface: population ~ h^2 */
            if (scale < 0.05) scale = 0.05;
            if (scale > 8.0) scale = 8.0;
            if (scale < 0.7 || scale > 1.4) {
                grid_free(&g[0]);
                h *= scale;
                rc = grid_build(&g[0], xyz, n, h, bounds);
            }
        }
    }
    /* the queries split among the threads; each its own coarser grids (built when it needs them) */
    Grid own[RS_MAX_THREADS][RS_LEVELS];
    KnnJob jobs[RS_MAX_THREADS];
    double *sx = rc ? NULL : (double *)malloc(sizeof(double) * 3 * (size_t)(n ? n : 1));
    if (!rc && !sx) rc = 1;
    if (sx)
        for (int64_t s = 0; s < n; ++s) memcpy(sx + 3 * s, xyz + 3 * g[0].order[s], sizeof(double) * 3);
    int count = rc ? 0 : threads_for(q);
    memset(own, 0, sizeof(own));
    for (int t = 0; t < count; ++t) {
        own[t][0] = g[0];
        jobs[t] = (KnnJob){own[t], xyz, query, sx, n, k, head > 0 && head < k ? head : 0, t * q / count,
                           (t + 1) * q / count, bounds, d2, 0};
    }
    if (count) run_jobs(knn_queries, (char *)jobs, sizeof(KnnJob), count);
    for (int t = 0; t < count; ++t) {
        if (jobs[t].rc && !rc) rc = jobs[t].rc;
        for (int level = 1; level < RS_LEVELS; ++level) grid_free(&own[t][level]);
    }
    free(sx);
    grid_free(&g[0]);
    return rc == 0 ? 0 : rc == 1 ? -1 : -2;
}

/* ------------------------------------------------------------------ neighbourhood sums */

static inline void moments_of(const double *c, double *m) {
    double x = c[0], y = c[1], z = c[2];
    m[0] = x; m[1] = y; m[2] = z;
    m[3] = x * x; m[4] = y * y; m[5] = z * z;
    m[6] = x * y; m[7] = x * z; m[8] = y * z;
    m[9] = 1.0;
}

typedef struct {
    const double *c;
    const int64_t *indptr;
    const int32_t *indices;
    double *out;
    int64_t j0, j1; /* the rows written */
} MomentJob;

/* The rows [j0, j1) of rs_moment_sums: the rows before j1 read in ascending order, each adding its
 * moments to the rows j in [j0, j1) it holds, so each such row collects (U^T v)_j in ascending order and
 * is complete when it is reached. */
static void *moment_rows(void *arg) {
    MomentJob *job = (MomentJob *)arg;
    const double *c = job->c;
    const int64_t *indptr = job->indptr;
    const int32_t *indices = job->indices;
    double *out = job->out;
    const int64_t j0 = job->j0, j1 = job->j1;
    memset(out + 10 * j0, 0, sizeof(double) * 10 * (size_t)(j1 - j0));
    const int64_t s_last = indptr[j1];
    for (int64_t i = 0; i < j1; ++i) {
        double up[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0}, mi[10], mj[10];
        moments_of(c + 3 * i, mi);
        if (i < j0) { /* an earlier row: only its part of the column sums */
            for (int64_t s = indptr[i]; s < indptr[i + 1]; ++s) {
                int64_t j = indices[s];
                if (j < j0 || j >= j1) continue;
                double *dj = out + 10 * j;
                for (int t = 0; t < 10; ++t) dj[t] += mi[t];
            }
            continue;
        }
        for (int64_t s = indptr[i]; s < indptr[i + 1]; ++s) {
            int64_t j = indices[s];
            if (s + RS_AHEAD < s_last) { /* a later pair's point and row (this row's or the next ones') */
                int64_t ja = indices[s + RS_AHEAD];
                RS_PREFETCH(c + 3 * ja);
                RS_PREFETCH(out + 10 * ja);
                RS_PREFETCH(out + 10 * ja + 8);
            }
            moments_of(c + 3 * j, mj);
            for (int t = 0; t < 10; ++t) up[t] += mj[t];
            if (j < j1) {
                double *dj = out + 10 * j;
                for (int t = 0; t < 10; ++t) dj[t] += mi[t];
            }
        }
        double *oi = out + 10 * i;
        for (int t = 0; t < 10; ++t) {
            double total = up[t] + oi[t];
            oi[t] = total + mi[t];
        }
    }
    return NULL;
}

/* out (n, 10) = (U @ v + U^T @ v) + v, v = [x, y, z, xx, yy, zz, xy, xz, yz, 1] of the centred
 * points c (n, 3); U the CSR upper triangle (indptr int64, indices int32, rows ascending). As scipy:
 * (U v)_i summed along row i, (U^T v)_i over the rows i' < i in ascending order, then the two added,
 * then v_i. The rows are split among the threads (moment_rows); each row's sums are one thread's, in
 * that order. */
RS_EXPORT void rs_moment_sums(const double *c, int64_t n, const int64_t *indptr, const int32_t *indices,
                              double *out) {
    MomentJob jobs[RS_MAX_THREADS];
    int count = threads_for(n);
    for (int t = 0; t < count; ++t) {
        jobs[t] = (MomentJob){c, indptr, indices, out, t * n / count, (t + 1) * n / count};
    }
    run_jobs(moment_rows, (char *)jobs, sizeof(MomentJob), count);
}

/* out (n, ncol) = bincount(i, v[j]) + bincount(j, v[i]) for each column of v (n, ncol), each bincount
 * summed in pair order (numpy's). `scratch` (n, ncol). */
RS_EXPORT void rs_pair_sums(const int32_t *pi, const int32_t *pj, int64_t m, const double *v, int64_t n,
                            int64_t ncol, double *out, double *scratch) {
    memset(out, 0, sizeof(double) * (size_t)(n * ncol));
    memset(scratch, 0, sizeof(double) * (size_t)(n * ncol));
    for (int64_t s = 0; s < m; ++s) {
        int64_t a = pi[s], b = pj[s];
        for (int64_t t = 0; t < ncol; ++t) {
            out[a * ncol + t] += v[b * ncol + t];
            scratch[b * ncol + t] += v[a * ncol + t];
        }
    }
    for (int64_t e = 0; e < n * ncol; ++e) out[e] += scratch[e];
}

/* ------------------------------------------------------------------ connected components */

static inline int64_t uf_find(int64_t *parent, int64_t x) {
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return x;
}

/* labels (n,) int32: components of the graph of the m edges (u, v), numbered 0, 1, ... in the order of
 * their smallest point. Returns the number of components, or -1 out of memory. */
RS_EXPORT int64_t rs_components(int64_t n, const int32_t *u, const int32_t *v, int64_t m, int32_t *labels) {
    int64_t *parent = (int64_t *)malloc(sizeof(int64_t) * (size_t)(n ? n : 1));
    if (!parent) return -1;
    for (int64_t i = 0; i < n; ++i) parent[i] = i;
    for (int64_t e = 0; e < m; ++e) {
        int64_t a = uf_find(parent, u[e]), b = uf_find(parent, v[e]);
        if (a == b) continue;
        if (a < b) parent[b] = a; else parent[a] = b; /* the smaller index is the root */
    }
    int64_t count = 0;
    for (int64_t i = 0; i < n; ++i) {
        int64_t root = uf_find(parent, i);
        if (root == i) labels[i] = (int32_t)count++;
        else labels[i] = labels[root]; /* root < i: already numbered */
    }
    free(parent);
    return count;
}

/* ------------------------------------------------------------------ growth criteria */

/* keep (m,) uint8: which pairs pass the growth criteria, each evaluated as growth_edges' numpy:
 * |(a0 b0 + a1 b1) + a2 b2| >= cos_min on the float32 normals (2.14); with colour (ncol 6),
 * not ((|a3 - b3| + |a4 - b4|) + |a5 - b5| > eps) on the float32 chromaticities (2.13, NaN passes), eps being
 * eps_in where in_range is given and set at both ends, else eps_c;
 * active[i] and active[j] when active is given; ((dx^2 + dy^2) + dz^2 <= d2_max) in float64 when xyz
 * is given (2.12). table (n, ncol) float32. */
static void growth_edges_range(const int32_t *pi, const int32_t *pj, int64_t e0, int64_t m, const float *table,
                               int64_t ncol, float cos_min, int use_color, float eps_c, const uint8_t *in_range,
                               float eps_in, const uint8_t *active, const double *xyz, double d2_max,
                               uint8_t *keep) {
    for (int64_t e = e0; e < m; ++e) {
        const int64_t i = pi[e], j = pj[e];
        if (e + RS_AHEAD < m) { /* a later pair's far end (the pairs come grouped by their near end) */
            RS_PREFETCH(table + ncol * (int64_t)pj[e + RS_AHEAD]);
            if (xyz) RS_PREFETCH(xyz + 3 * (int64_t)pj[e + RS_AHEAD]);
        }
        const float *a = table + ncol * i, *b = table + ncol * j;
        float p0 = a[0] * b[0], p1 = a[1] * b[1], p2 = a[2] * b[2];
        float dot = (p0 + p1) + p2;
        int ok = fabsf(dot) >= cos_min;
        if (use_color) {
            float dc = (fabsf(a[3] - b[3]) + fabsf(a[4] - b[4])) + fabsf(a[5] - b[5]);
            float eps = (in_range && in_range[i] && in_range[j]) ? eps_in : eps_c;
            ok &= !(dc > eps);
        }
        if (active) ok &= (active[i] != 0) & (active[j] != 0);
        if (xyz) {
            const double *u = xyz + 3 * i, *v = xyz + 3 * j;
            double dx = u[0] - v[0], dy = u[1] - v[1], dz = u[2] - v[2];
            double d2 = dx * dx + dy * dy;
            d2 += dz * dz;
            ok &= d2 <= d2_max;
        }
        keep[e] = (uint8_t)ok;
    }
}

typedef struct {
    const int32_t *pi, *pj;
    int64_t e0, e1; /* the pairs [e0, e1) */
    const float *table;
    int64_t ncol;
    float cos_min, eps_c;
    int use_color;
    const uint8_t *in_range;
    float eps_in;
    const uint8_t *active;
    const double *xyz;
    double d2_max;
    uint8_t *keep;
} GrowthJob;

static void *growth_edges_job(void *arg) {
    GrowthJob *j = (GrowthJob *)arg;
    growth_edges_range(j->pi, j->pj, j->e0, j->e1, j->table, j->ncol, j->cos_min, j->use_color, j->eps_c,
                       j->in_range, j->eps_in, j->active, j->xyz, j->d2_max, j->keep);
    return NULL;
}

/* Each pair's verdict depends on that pair alone, so the pairs are split among the threads (the same bits). */
RS_EXPORT void rs_growth_edges(const int32_t *pi, const int32_t *pj, int64_t m, const float *table, int64_t ncol,
                               float cos_min, int use_color, float eps_c, const uint8_t *in_range, float eps_in,
                               const uint8_t *active, const double *xyz, double d2_max, uint8_t *keep) {
    GrowthJob jobs[RS_MAX_THREADS];
    int count = threads_for(m);
    for (int t = 0; t < count; ++t)
        jobs[t] = (GrowthJob){pi, pj, t * m / count, (t + 1) * m / count, table, ncol, cos_min, eps_c, use_color,
                              in_range, eps_in, active, xyz, d2_max, keep};
    run_jobs(growth_edges_job, (char *)jobs, sizeof(GrowthJob), count);
}

/* ------------------------------------------------------------------ cluster hops */

/* out (n,) int32: `clusters` grown `hops` hops along the edges (u, v), both directions, into points
 * with allowed[p] != 0 that have no cluster (< 0) yet; a point reached from several clusters in one
 * hop joins the largest id. With degree (n,) (each point's neighbour count), a point is entered only
 * when the edges reaching it from clustered points in that hop number at least min_share x its degree
 * (the comparison in float64, as numpy's). target, reached (n,) int32 scratch (reached: with degree). */
RS_EXPORT void rs_hop(int64_t n, const int32_t *u, const int32_t *v, int64_t m, const uint8_t *allowed,
                      int64_t hops, const int32_t *clusters, const int64_t *degree, double min_share, int32_t *out,
                      int32_t *target, int32_t *reached) {
    memcpy(out, clusters, sizeof(int32_t) * (size_t)n);
    for (int64_t step = 0; step < hops; ++step) {
        int any = 0;
        for (int64_t i = 0; i < n; ++i) target[i] = -1;
        if (degree) {
            memset(reached, 0, sizeof(int32_t) * (size_t)n);
            for (int64_t e = 0; e < m; ++e) {
                int32_t a = u[e], b = v[e];
                int32_t ca = out[a], cb = out[b];
                if (allowed[b] && ca >= 0 && cb < 0) reached[b]++;
                if (allowed[a] && cb >= 0 && ca < 0) reached[a]++;
            }
        }
        for (int64_t e = 0; e < m; ++e) {
            int32_t a = u[e], b = v[e];
            int32_t ca = out[a], cb = out[b];
            if (allowed[b] && ca >= 0 && cb < 0 && ca > target[b]
                && (!degree || (double)reached[b] >= min_share * (double)degree[b])) { target[b] = ca; any = 1; }
            if (allowed[a] && cb >= 0 && ca < 0 && cb > target[a]
                && (!degree || (double)reached[a] >= min_share * (double)degree[a])) { target[a] = cb; any = 1; }
        }
        if (!any) break;
        for (int64_t i = 0; i < n; ++i)
            if (target[i] >= 0) out[i] = target[i];
    }
}

/* ------------------------------------------------------------------ pair normal cosines */

/* out (k,): |cos| of the angle between the unit normals (n, 3) of the pairs (pi[e], pj[e]) for e = index[t],
 * as decision.pair_cos computes it in numpy: |(a0 b0 + a1 b1) + a2 b2|, each product rounded. */
RS_EXPORT void rs_pair_cos(const double *normals, const int32_t *pi, const int32_t *pj, const int64_t *index,
                           int64_t k, double *out) {
    for (int64_t t = 0; t < k; ++t) {
        if (t + RS_AHEAD < k) { /* a later pair's two rows */
            RS_PREFETCH(normals + 3 * (int64_t)pi[index[t + RS_AHEAD]]);
            RS_PREFETCH(normals + 3 * (int64_t)pj[index[t + RS_AHEAD]]);
        }
        const int64_t e = index[t];
        const double *a = normals + 3 * (int64_t)pi[e], *b = normals + 3 * (int64_t)pj[e];
        double p0 = a[0] * b[0], p1 = a[1] * b[1], p2 = a[2] * b[2];
        out[t] = fabs((p0 + p1) + p2);
    }
}

/* ------------------------------------------------------------------ per-label normal moments */

/* decision._normal_eigen's sums: out (k, 6) the per-label sums of n_i n_j for (i, j) = (0,0) (0,1) (0,2) (1,1)
 * (1,2) (2,2), each product times wt when wt is given ((n_i n_j) wt, as numpy forms prod * w), count (k,) the
 * labels' point counts (or their summed weights), all in point order (numpy's bincount). */
RS_EXPORT void rs_normal_moments(const double *normals, const int64_t *label, const double *wt, int64_t m, int64_t k,
                                 double *out, double *count) {
    memset(out, 0, sizeof(double) * 6 * (size_t)k);
    memset(count, 0, sizeof(double) * (size_t)k);
    for (int64_t i = 0; i < m; ++i) {
        const double *n = normals + 3 * i;
        double *o = out + 6 * label[i];
        double p[6] = {n[0] * n[0], n[0] * n[1], n[0] * n[2], n[1] * n[1], n[1] * n[2], n[2] * n[2]};
        if (wt) {
            const double w = wt[i];
            for (int c = 0; c < 6; ++c) o[c] += p[c] * w;
            count[label[i]] += w;
        } else {
            for (int c = 0; c < 6; ++c) o[c] += p[c];
            count[label[i]] += 1.0;
        }
    }
}

/* out (m,): ((n0 a0 + n1 a1) + n2 a2)^2, each point's normal n against its label's axis a (axes (k, 3)), the order
 * decision._trim_rounds writes in numpy. */
RS_EXPORT void rs_axis_sq(const double *normals, const int64_t *label, const double *axes, int64_t m, double *out) {
    for (int64_t i = 0; i < m; ++i) {
        const double *n = normals + 3 * i, *a = axes + 3 * label[i];
        const double p0 = n[0] * a[0], p1 = n[1] * a[1], p2 = n[2] * a[2];
        const double c = (p0 + p1) + p2;
        out[i] = c * c;
    }
}

/* ------------------------------------------------------------------ circle fits */

/* decision._circle's sums, in its numpy order (each bincount a pass in point order). x, y (m,): the points'
 * coordinates across their cluster's axis, label (m,) in [0, k), wt (m,) 0/1. Out: sums (9, k) = n, sxx, sxy,
 * syy, sx, sy, s(x r2), s(y r2), s(r2) of the centred coordinates (x - its cluster's weighted mean), and those
 * centred coordinates into xc, yc (m,). mean (2, k) scratch. */
RS_EXPORT void rs_circle_sums(const double *x, const double *y, const int64_t *label, const double *wt, int64_t m,
                              int64_t k, double *sums, double *mean, double *xc, double *yc) {
    double *n = sums, *sxx = sums + k, *sxy = sums + 2 * k, *syy = sums + 3 * k, *sx = sums + 4 * k,
           *sy = sums + 5 * k, *bx = sums + 6 * k, *by = sums + 7 * k, *br = sums + 8 * k;
    double *mx = mean, *my = mean + k;
    memset(sums, 0, sizeof(double) * 9 * (size_t)k);
    memset(mean, 0, sizeof(double) * 2 * (size_t)k);
    for (int64_t i = 0; i < m; ++i) n[label[i]] += wt[i];
    for (int64_t i = 0; i < m; ++i) mx[label[i]] += x[i] * wt[i];
    for (int64_t i = 0; i < m; ++i) my[label[i]] += y[i] * wt[i];
    for (int64_t l = 0; l < k; ++l) {
        double w = n[l] > 1.0 ? n[l] : 1.0; /* np.maximum(n, 1.0) */
        mx[l] /= w;
        my[l] /= w;
    }
    for (int64_t i = 0; i < m; ++i) {
        const int64_t l = label[i];
        const double u = x[i] - mx[l], v = y[i] - my[l], w = wt[i];
        xc[i] = u;
        yc[i] = v;
        const double uu = u * u, vv = v * v, r2 = uu + vv;
        sxx[l] += uu * w;
        sxy[l] += (u * v) * w;
        syy[l] += vv * w;
        sx[l] += u * w;
        sy[l] += v * w;
        bx[l] += (u * r2) * w;
        by[l] += (v * r2) * w;
        br[l] += r2 * w;
    }
}

/* d (m,) = hypot(xc - cx[l], yc - cy[l]) - radius[l], and ss (k,) += (d d) wt per label, in point order. */
RS_EXPORT void rs_circle_dist(const double *xc, const double *yc, const int64_t *label, const double *wt, int64_t m,
                              int64_t k, const double *cx, const double *cy, const double *radius, double *d,
                              double *ss) {
    memset(ss, 0, sizeof(double) * (size_t)k);
    for (int64_t i = 0; i < m; ++i) {
        const int64_t l = label[i];
        const double e = hypot(xc[i] - cx[l], yc[i] - cy[l]) - radius[l];
        d[i] = e;
        ss[l] += (e * e) * wt[i];
    }
}

/* ------------------------------------------------------------------ pair masks */

/* keep (m,) uint8: (bits[i] & bits[j] & both) == both, and ((bits[i] | bits[j]) & either) == either,
 * and where[e] when where is given. */
typedef struct {
    const int32_t *pi, *pj;
    int64_t e0, e1; /* the pairs [e0, e1) */
    const uint8_t *bits, *where;
    uint8_t both, either;
    uint8_t *keep;
} MaskJob;

static void *pair_mask_job(void *arg) {
    const MaskJob *j = (const MaskJob *)arg;
    const uint8_t b = j->both, a = j->either;
    for (int64_t e = j->e0; e < j->e1; ++e) {
        uint8_t x = j->bits[j->pi[e]], y = j->bits[j->pj[e]];
        int ok = ((x & y & b) == b) & (((x | y) & a) == a);
        if (j->where) ok &= j->where[e] != 0;
        j->keep[e] = (uint8_t)ok;
    }
    return NULL;
}

RS_EXPORT void rs_pair_mask(const int32_t *pi, const int32_t *pj, int64_t m, const uint8_t *bits, int both,
                            int either, const uint8_t *where, uint8_t *keep) {
    MaskJob jobs[RS_MAX_THREADS];
    int count = threads_for(m); /* each pair's bit depends on that pair alone: the same bits on any number */
    for (int t = 0; t < count; ++t)
        jobs[t] = (MaskJob){pi, pj, t * m / count, (t + 1) * m / count, bits, where, (uint8_t)both, (uint8_t)either,
                            keep};
    run_jobs(pair_mask_job, (char *)jobs, sizeof(MaskJob), count);
}

/* The pairs that rs_pair_mask keeps, compacted in their order into out_i, out_j (room for m each): one pass,
 * no mask. Returns how many. */
RS_EXPORT int64_t rs_pair_select(const int32_t *pi, const int32_t *pj, int64_t m, const uint8_t *bits, int both,
                                 int either, const uint8_t *where, int32_t *out_i, int32_t *out_j) {
    const uint8_t b = (uint8_t)both, a = (uint8_t)either;
    int64_t k = 0;
    for (int64_t e = 0; e < m; ++e) {
        if (e + RS_AHEAD < m) {
            RS_PREFETCH(bits + pi[e + RS_AHEAD]);
            RS_PREFETCH(bits + pj[e + RS_AHEAD]);
        }
        const int32_t i = pi[e], j = pj[e];
        uint8_t x = bits[i], y = bits[j];
        int ok = ((x & y & b) == b) & (((x | y) & a) == a);
        if (where) ok &= where[e] != 0;
        out_i[k] = i; /* written without a branch, kept when ok */
        out_j[k] = j;
        k += ok;
    }
    return k;
}

/* The pairs (i, j) grouped by their ends' labels (label (n,) int32, -1 for none) and flags (flag (n,) uint8):
 * the indices (ascending) of the pairs whose two ends hold the same label >= 0 into same, that label into
 * same_label, and those of the pairs whose two ends are both flagged into both (each with room for m);
 * counts[0] and counts[1] how many. `code` (n,) int64 scratch: 2 (label + 1) + flag, one gather a pair end. */
RS_EXPORT void rs_label_pairs(const int32_t *pi, const int32_t *pj, int64_t m, const int32_t *label,
                              const uint8_t *flag, int64_t n, int64_t *code, int64_t *counts, int64_t *same,
                              int32_t *same_label, int64_t *both) {
    for (int64_t p = 0; p < n; ++p) code[p] = 2 * ((int64_t)label[p] + 1) + (flag[p] != 0);
    int64_t ns = 0, nb = 0;
    for (int64_t e = 0; e < m; ++e) {
        if (e + RS_AHEAD < m) RS_PREFETCH(code + pj[e + RS_AHEAD]);
        const int64_t x = code[pi[e]], y = code[pj[e]];
        const int in_same = ((x | 1) == (y | 1)) & (x >= 2), in_both = (int)(x & y & 1);
        if (in_same) { same[ns] = e; same_label[ns] = (int32_t)((x >> 1) - 1); }
        if (in_both) both[nb] = e;
        ns += in_same;
        nb += in_both;
    }
    counts[0] = ns;
    counts[1] = nb;
}

/* ------------------------------------------------------------------ nearest labelled point */

#define RS_LEAF 32

typedef struct {
    double lo[3], hi[3]; /* the tight box of the node's points */
    int32_t a0, a1;      /* its points: [a0, a1) of the tree's order */
    int32_t left, right; /* children (-1: a leaf) */
} KdNode;

typedef struct {
    KdNode *nodes;
    int64_t n_nodes;
    double *sx;   /* (n, 3) coordinates in tree order */
    int32_t *sl;  /* (n,) labels in tree order */
} KdTree;

/* Puts the k-th smallest (by coordinate d) of the rows [a0, a1) of the tree's sx (with their labels) at k,
 * smaller ones before, larger after: the rows themselves are moved (read in sequence, not through a
 * permutation). */
static void kd_select(KdTree *t, int d, int64_t a0, int64_t a1, int64_t k) {
    double *sx = t->sx;
    int32_t *sl = t->sl;
    while (a1 - a0 > 1) {
        int64_t mid = a0 + (a1 - a0) / 2;
        double x0 = sx[3 * a0 + d], x1 = sx[3 * mid + d], x2 = sx[3 * (a1 - 1) + d];
        double pivot = x0 < x1 ? (x1 < x2 ? x1 : (x0 < x2 ? x2 : x0)) : (x0 < x2 ? x0 : (x1 < x2 ? x2 : x1));
        int64_t i = a0, j = a1 - 1;
        while (i <= j) { /* Hoare partition around the pivot's value */
            while (sx[3 * i + d] < pivot) ++i;
            while (sx[3 * j + d] > pivot) --j;
            if (i <= j) {
                for (int e = 0; e < 3; ++e) {
                    double v = sx[3 * i + e];
                    sx[3 * i + e] = sx[3 * j + e];
                    sx[3 * j + e] = v;
                }
                int32_t l = sl[i];
                sl[i] = sl[j];
                sl[j] = l;
                ++i;
                --j;
            }
        }
        if (k <= j) a1 = j + 1;
        else if (k >= i) a0 = i;
        else return;
    }
}

/* Builds the node over the rows [a0, a1) of the tree's sx and its subtree; returns its index. */
static int32_t kd_build_node(KdTree *t, int64_t a0, int64_t a1) {
    int32_t id = (int32_t)t->n_nodes++;
    KdNode *node = &t->nodes[id];
    const double *sx = t->sx;
    for (int d = 0; d < 3; ++d) node->lo[d] = node->hi[d] = sx[3 * a0 + d];
    for (int64_t a = a0 + 1; a < a1; ++a)
        for (int d = 0; d < 3; ++d) {
            double v = sx[3 * a + d];
            if (v < node->lo[d]) node->lo[d] = v;
            if (v > node->hi[d]) node->hi[d] = v;
        }
    node->a0 = (int32_t)a0;
    node->a1 = (int32_t)a1;
    node->left = node->right = -1;
    int d = 0;
    for (int e = 1; e < 3; ++e)
        if (node->hi[e] - node->lo[e] > node->hi[d] - node->lo[d]) d = e;
    if (a1 - a0 <= RS_LEAF || !(node->hi[d] > node->lo[d])) return id; /* few points, or all in one place */
    int64_t mid = a0 + (a1 - a0) / 2;
    kd_select(t, d, a0, a1, mid);
    int32_t left = kd_build_node(t, a0, mid);
    int32_t right = kd_build_node(t, mid, a1);
    t->nodes[id].left = left;
    t->nodes[id].right = right;
    return id;
}

/* The squared distance from p to a node's box, each gap rounded as the coordinates' differences are
 * (and summed x, y, z in that order): never more than the squared distance to any point inside it. */
static inline double kd_box_d2(const KdNode *node, const double *p) {
    double s = 0.0;
    for (int d = 0; d < 3; ++d) {
        double g = p[d] < node->lo[d] ? p[d] - node->lo[d] : p[d] > node->hi[d] ? p[d] - node->hi[d] : 0.0;
        s += g * g;
    }
    return s;
}

#define RS_NEAR_BLOCK 1024 /* queries answered one after the other by one thread */

typedef struct {
    const KdTree *t;
    const double *query;
    const int64_t *order; /* the queries in the order answered (near ones together) */
    double bound2;
    int64_t a0, a1;       /* order[a0, a1) in blocks of RS_NEAR_BLOCK: this job's are the blocks a0 / RS_NEAR_BLOCK,
                           * + stride, + 2 stride, ... (interleaved: the near and far parts of the scene shared) */
    int64_t stride;
    double *out_d2;
    int32_t *out_label;
    const uint8_t *near;  /* NULL, or a dense grid of cells: 0 where no point lies within the bound */
    double near_lo[3], near_inv;
    int64_t near_dims[3];
} NearestJob;

/* A dense grid over the points' box grown by a cell on every side, cell h a little over the bound: 1 in the
 * cells within one cell (Chebyshev) of a point's, so that a query whose cell holds 0 has no point within the
 * bound (each coordinate difference under the bound moves the cell by at most one, rounding included). NULL
 * where the grid would be large beside the work (then every query is searched). */
static uint8_t *near_cells(const double *xyz, int64_t n, int64_t q, double bound, double *lo, double *inv,
                           int64_t *dims) {
    double b[6], big = 0.0, total = 1.0;
    point_bounds(xyz, n, b);
    for (int d = 0; d < 6; ++d) big = fabs(b[d]) > big ? fabs(b[d]) : big;
    double h = bound * (1.0 + 1e-6) + 1e-12 * big; /* above the bound by far more than the rounding */
    if (!(h > 0) || !isfinite(h)) return NULL;
    for (int d = 0; d < 3; ++d) {
        lo[d] = b[d] - h;
        double cells = floor((b[3 + d] - b[d]) / h) + 3.0;
        if (!(cells < 1e7)) return NULL;
        dims[d] = (int64_t)cells;
        total *= cells;
    }
    if (!(total <= 4.0 * (double)(n + q) + 65536.0)) return NULL;
    uint8_t *near = (uint8_t *)calloc((size_t)total, 1);
    if (!near) return NULL;
    *inv = 1.0 / h;
    const int64_t sx = 1, sy = dims[0], sz = dims[0] * dims[1];
    for (int64_t i = 0; i < n; ++i) {
        int64_t c[3];
        for (int d = 0; d < 3; ++d) {
            int64_t v = (int64_t)floor((xyz[3 * i + d] - lo[d]) * *inv);
            c[d] = v < 1 ? 1 : v > dims[d] - 2 ? dims[d] - 2 : v;
        }
        int64_t base = c[0] * sx + c[1] * sy + c[2] * sz;
        if (near[base] & 2) continue; /* this cell's neighbours already marked */
        for (int64_t dz = -1; dz <= 1; ++dz)
            for (int64_t dy = -1; dy <= 1; ++dy)
                for (int64_t dx = -1; dx <= 1; ++dx) near[base + dx * sx + dy * sy + dz * sz] |= 1;
        near[base] |= 2;
    }
    return near;
}

/* 1 where the query p may have a point within the bound (see near_cells). */
static inline int near_cell(const NearestJob *job, const double *p) {
    int64_t idx = 0, stride = 1;
    for (int d = 0; d < 3; ++d) {
        double f = floor((p[d] - job->near_lo[d]) * job->near_inv);
        if (!(f >= 0.0 && f < (double)job->near_dims[d])) return 0; /* outside the grown box: none near */
        idx += (int64_t)f * stride;
        stride *= job->near_dims[d];
    }
    return job->near[idx] != 0;
}

/* order (q,): the queries sorted by the cell of a grid of cell h they lie in (cells in raster order; an LSD
 * radix sort, stable), so that queries answered one after the other are near each other whatever the
 * input order (the tree's nodes and leaves they visit are then warm, and each starts from a close bound).
 * The identity where the grid would be too large. 0, or 1 out of memory. */
static int query_order(const double *query, int64_t q, double h, int64_t *order) {
    double bounds[6];
    point_bounds(query, q, bounds);
    double cells[3], total = 1.0;
    for (int d = 0; d < 3; ++d) {
        cells[d] = floor((bounds[3 + d] - bounds[d]) / h) + 1.0;
        total *= cells[d];
    }
    for (int64_t a = 0; a < q; ++a) order[a] = a;
    if (!(h > 0) || !(total < 4e18)) return 0;
    uint64_t *key = (uint64_t *)malloc(sizeof(uint64_t) * (size_t)(q ? q : 1));
    if (!key) return 1;
    uint64_t d0 = (uint64_t)cells[0], d1 = (uint64_t)cells[1];
    for (int64_t a = 0; a < q; ++a) {
        const double *p = query + 3 * a;
        uint64_t c[3];
        for (int d = 0; d < 3; ++d) {
            double f = floor((p[d] - bounds[d]) / h);
            c[d] = f < 0 ? 0 : (uint64_t)f;
        }
        key[a] = c[0] + d0 * (c[1] + d1 * c[2]);
    }
    int rc = radix_sort_pairs(key, order, q);
    free(key);
    return rc;
}

static void *nearest_queries(void *arg) {
    NearestJob *job = (NearestJob *)arg;
    const KdTree *t = job->t;
    const KdNode *nodes = t->nodes;
    int32_t stack[256];
    double stack_d2[256];
    int32_t last = -1; /* the previous query's nearest point (tree order): the queries come sorted by place */
    for (int64_t u = job->a0; u < job->a1; ++u) {
        if (u > job->a0 && u % RS_NEAR_BLOCK == 0) { /* this block done: on to this job's next one */
            u += (job->stride - 1) * RS_NEAR_BLOCK;
            if (u >= job->a1) break;
        }
        const int64_t a = job->order[u];
        const double *p = job->query + 3 * a;
        if (job->near && !near_cell(job, p)) { /* no point within the bound: what the search would find */
            job->out_d2[a] = INFINITY;
            job->out_label[a] = -1;
            continue;
        }
        double lim = job->bound2; /* accepted: d2 < lim (the bound, then the best found) */
        int found = 0, tie = 0;
        int32_t label = -1, best = -1;
        int top = 0;
        if (last >= 0) { /* a first bound from a real point: a point only, so every tie is still seen */
            double d2 = sq_dist(p, t->sx + 3 * (int64_t)last);
            if (d2 < lim) {
                lim = d2;
                label = t->sl[last];
                best = last;
                found = 1;
            }
        }
        double r2 = kd_box_d2(&nodes[0], p);
        if (r2 < lim) { stack[0] = 0; stack_d2[0] = r2; top = 1; }
        while (top) {
            --top;
            int32_t id = stack[top];
            double bd2 = stack_d2[top];
            if (found ? bd2 > lim : bd2 >= lim) continue; /* (equal to the best: it may hold a tie) */
            const KdNode *node = &nodes[id];
            if (node->left < 0) {
                for (int32_t s = node->a0; s < node->a1; ++s) {
                    double d2 = sq_dist(p, t->sx + 3 * (int64_t)s); /* p first, as cKDTree has it */
                    if (d2 < lim) {
                        lim = d2;
                        label = t->sl[s];
                        best = s;
                        found = 1;
                        tie = 0;
                    } else if (found && d2 == lim && t->sl[s] != label) {
                        tie = 1;
                    }
                }
                continue;
            }
            double dl = kd_box_d2(&nodes[node->left], p), dr = kd_box_d2(&nodes[node->right], p);
            int32_t near = dl <= dr ? node->left : node->right, far = dl <= dr ? node->right : node->left;
            double dn = dl <= dr ? dl : dr, df = dl <= dr ? dr : dl;
            if (top + 2 > 256) { top = -1; break; } /* cannot happen (depth < 40): declined below */
            if (found ? df <= lim : df < lim) { stack[top] = far; stack_d2[top] = df; ++top; }
            if (found ? dn <= lim : dn < lim) { stack[top] = near; stack_d2[top] = dn; ++top; }
        }
        if (top < 0) { job->out_label[a] = -3; continue; }
        last = best;
        job->out_d2[a] = found ? lim : INFINITY;
        job->out_label[a] = found ? (tie ? -2 : label) : -1;
    }
    return NULL;
}

/* For each of the q query points, among the n points (labels (n,) int32 >= 0) whose squared distance to
 * it is below bound^2 (d2 summed x, y, z as scipy's cKDTree sums it, bound^2 computed as it does): the
 * smallest d2 into out_d2 and that point's label into out_label; -1 and inf where there is none; -2
 * where points of different labels share the smallest d2 (which of them cKDTree returns depends on its
 * tree: the caller asks it). A kd-tree of tight boxes, searched nearest box first; a box is skipped only
 * when its distance (never above its points') exceeds the best, so every tie is seen. Queries split
 * among the threads. Returns 0, -1 out of memory. */
RS_EXPORT int rs_nearest_label(const double *xyz, int64_t n, const int32_t *labels, const double *query, int64_t q,
                               double bound, double *out_d2, int32_t *out_label) {
    if (q <= 0) return 0;
    double bound2 = bound * bound;
    if (n <= 0) {
        for (int64_t a = 0; a < q; ++a) { out_d2[a] = INFINITY; out_label[a] = -1; }
        return 0;
    }
    KdTree t;
    memset(&t, 0, sizeof(t));
    t.nodes = (KdNode *)malloc(sizeof(KdNode) * (size_t)(2 * (n / (RS_LEAF / 2) + 2)));
    t.sx = (double *)malloc(sizeof(double) * 3 * (size_t)n);
    t.sl = (int32_t *)malloc(sizeof(int32_t) * (size_t)n);
    int rc = 0;
    if (!t.nodes || !t.sx || !t.sl) rc = -1;
    else {
        memcpy(t.sx, xyz, sizeof(double) * 3 * (size_t)n);
        memcpy(t.sl, labels, sizeof(int32_t) * (size_t)n);
        kd_build_node(&t, 0, n);
        int64_t *order = (int64_t *)malloc(sizeof(int64_t) * (size_t)q);
        /* (one leaf: every query reads all its points, in any order) */
        if (!order || query_order(query, q, n <= RS_LEAF ? 0.0 : 0.25 * bound, order)) {
            free(order);
            rc = -1;
        } else {
            NearestJob jobs[RS_MAX_THREADS];
            double lo[3] = {0, 0, 0}, inv = 0.0;
            int64_t dims[3] = {0, 0, 0};
            uint8_t *near = n > RS_LEAF ? near_cells(xyz, n, q, bound, lo, &inv, dims) : NULL;
            int count = threads_for(q);
            for (int k = 0; k < count; ++k)
                jobs[k] = (NearestJob){&t, query, order, bound2, (int64_t)k * RS_NEAR_BLOCK, q, count, out_d2,
                                       out_label, near, {lo[0], lo[1], lo[2]}, inv, {dims[0], dims[1], dims[2]}};
            run_jobs(nearest_queries, (char *)jobs, sizeof(NearestJob), count);
            free(near);
            free(order);
            for (int64_t a = 0; a < q && !rc; ++a)
                if (out_label[a] == -3) rc = -1;
        }
    }
    free(t.nodes);
    free(t.sx);
    free(t.sl);
    return rc;
}

/* ------------------------------------------------------------------ 3x3 eigen solve (around numpy's cos) */

/* The first part of geometry.features._eigen3 on each row of the moment sums (n, 10): the covariance
 * entries (mean of the products less the products of the means), q, p, and what numpy then takes to
 * arccos. work (n, 8) receives a00, a11, a22, a01, a02, a12, q, p; safe (n,) p where p > 0 else 1 (numpy
 * then cubes it: its power is not C's pow); det (n,) the determinant of M - q I. numpy's expressions, in
 * its order. */
RS_EXPORT void rs_eigen_prep(const double *sums, int64_t n, double *work, double *safe, double *det) {
    for (int64_t i = 0; i < n; ++i) {
        const double *s = sums + 10 * i;
        double cnt = s[9], m[9];
        for (int t = 0; t < 9; ++t) m[t] = s[t] / cnt;
        double mx = m[0], my = m[1], mz = m[2];
        double a00 = m[3] - mx * mx, a11 = m[4] - my * my, a22 = m[5] - mz * mz;
        double a01 = m[6] - mx * my, a02 = m[7] - mx * mz, a12 = m[8] - my * mz;
        double q = ((a00 + a11) + a22) / 3.0;
        double b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
        double p2 = ((b00 * b00 + b11 * b11) + b22 * b22) + 2.0 * ((a01 * a01 + a02 * a02) + a12 * a12);
        double p = sqrt(p2 / 6.0);
        double *w = work + 8 * i;
        w[0] = a00; w[1] = a11; w[2] = a22; w[3] = a01; w[4] = a02; w[5] = a12; w[6] = q; w[7] = p;
        safe[i] = p > 0 ? p : 1.0;
        det[i] = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)) + a02 * (a01 * a12 - b11 * a02);
    }
}

/* numpy's maximum(x, lo): NaN propagates */
static inline double np_maximum(double x, double lo) { return x != x ? x : (x > lo ? x : lo); }

/* The rest of _eigen3 from rs_eigen_prep's work and numpy's cos(phi), cos(phi + 2 pi / 3): values (n, 3)
 * l1, l2, l3; v3 (n, 3) the normalised largest cross product of the rows of M - l3 I; ill (n,) where
 * numpy's eigh solves the row again. The same expressions in the same order. */
RS_EXPORT void rs_eigen_finish(const double *work, int64_t n, const double *cos1, const double *cos3, double *values,
                               double *v3, uint8_t *ill) {
    for (int64_t i = 0; i < n; ++i) {
        const double *w = work + 8 * i;
        double a00 = w[0], a11 = w[1], a22 = w[2], a01 = w[3], a02 = w[4], a12 = w[5], q = w[6], p = w[7];
        double l1 = q + (2.0 * p) * cos1[i];
        double l3 = q + (2.0 * p) * cos3[i];
        double l2 = (3.0 * q - l1) - l3;
        double c0 = a00 - l3, c1 = a11 - l3, c2 = a22 - l3;
        double x01 = a01 * a12 - a02 * c1, y01 = a02 * a01 - c0 * a12, z01 = c0 * c1 - a01 * a01;
        double x02 = a01 * c2 - a02 * a12, y02 = a02 * a02 - c0 * c2, z02 = -y01;
        double x12 = c1 * c2 - a12 * a12, y12 = -x02, z12 = x01;
        double n01 = (x01 * x01 + y01 * y01) + z01 * z01;
        double n02 = (x02 * x02 + y02 * y02) + z02 * z02;
        double n12 = (x12 * x12 + y12 * y12) + z12 * z12;
        int first = (n01 >= n02) & (n01 >= n12);
        int second = !first & (n02 >= n12);
        double vx = first ? x01 : second ? x02 : x12;
        double vy = first ? y01 : second ? y02 : y12;
        double vz = first ? z01 : second ? z02 : z12;
        double n2 = first ? n01 : second ? n02 : n12;
        double gap = (l2 - l3) * (l1 - l3);
        double g = 1e-6 * np_maximum(gap, 0.0), l = np_maximum(l1, 1e-300);
        ill[i] = (uint8_t)(!(n2 > g * g) | !(gap > 1e-12 * (l * l)));
        double norm = sqrt(n2 > 0 ? n2 : 1.0);
        double *val = values + 3 * i, *v = v3 + 3 * i;
        val[0] = l1; val[1] = l2; val[2] = l3;
        v[0] = vx / norm; v[1] = vy / norm; v[2] = vz / norm;
    }
}

/* ------------------------------------------------------------------ quantiles per label */

/* A double's bits as an unsigned key in numpy's ascending order (NaN last: every NaN the largest key);
 * -0.0 just below +0.0, which numpy holds equal (the caller checks that case). */
static inline uint64_t order_key(double v) {
    uint64_t b;
    memcpy(&b, &v, sizeof(b));
    if (v != v) return UINT64_MAX;
    return (b >> 63) ? ~b : b | 0x8000000000000000ULL;
}

static inline double from_key(uint64_t key) {
    uint64_t b = (key >> 63) ? key & 0x7fffffffffffffffULL : ~key;
    double v;
    memcpy(&v, &b, sizeof(v));
    return v;
}

/* out (nq, k) row-major: for each label g < k holding values, the element of rank floor(qs[j] (m - 1)) of
 * its m values in ascending order (numpy's order, NaN last), as decision.percentiles selects it (its rank
 * computed as numpy computes it); labels with no value are left as they are. labels (n,) int32 (wide 0)
 * or int64 (wide 1). Returns 0; 1 where numpy's answer would depend on its sort (the element is a NaN, or
 * a zero where the label holds zeros of both signs) or a label is outside [0, k): the caller takes numpy's
 * path; -1 out of memory. */
RS_EXPORT int rs_grouped_quantiles(const double *values, const void *labels, int wide, int64_t n, int64_t k,
                                   const double *qs, int64_t nq, double *out) {
    int64_t *start = (int64_t *)calloc((size_t)k + 1, sizeof(int64_t));
    int64_t *fill = (int64_t *)malloc(sizeof(int64_t) * (size_t)(k ? k : 1));
    uint64_t *keys = (uint64_t *)big_alloc(sizeof(uint64_t) * (size_t)(n ? n : 1));
    const int32_t *l32 = (const int32_t *)labels;
    const int64_t *l64 = (const int64_t *)labels;
    int64_t *by_rank = NULL;
    int rc = 0;
    if (!start || !fill || !keys) {
        rc = -1;
        goto done;
    }
    for (int64_t i = 0; i < n; ++i) {
        int64_t g = wide ? l64[i] : l32[i];
        if (g < 0 || g >= k) {
            rc = 1;
            goto done;
        }
        start[g + 1]++;
    }
    for (int64_t g = 0; g < k; ++g) start[g + 1] += start[g];
    memcpy(fill, start, sizeof(int64_t) * (size_t)k);
    for (int64_t i = 0; i < n; ++i) keys[fill[wide ? l64[i] : l32[i]]++] = order_key(values[i]);
    const uint64_t neg_zero = order_key(-0.0), pos_zero = order_key(0.0);
    /* the ranks asked in ascending order (by insertion: a handful): each selection then searches only above
     * the last one (a[0, r) <= a[r] <= a[r + 1, m) once a[r] is selected) */
    by_rank = (int64_t *)malloc(sizeof(int64_t) * (size_t)(nq ? nq : 1));
    if (!by_rank) {
        rc = -1;
        goto done;
    }
    for (int64_t j = 0; j < nq; ++j) {
        int64_t w = j;
        while (w > 0 && qs[by_rank[w - 1]] > qs[j]) { by_rank[w] = by_rank[w - 1]; --w; }
        by_rank[w] = j;
    }
    for (int64_t g = 0; g < k && !rc; ++g) {
        int64_t m = start[g + 1] - start[g], above = 0;
        if (m == 0) continue;
        uint64_t *a = keys + start[g];
        for (int64_t jj = 0; jj < nq && !rc; ++jj) {
            const int64_t j = by_rank[jj];
            double fr = floor(qs[j] * (double)(m - 1)); /* numpy: floor(q * (counts - 1)) */
            int64_t r = (int64_t)fr;
            if (!(fr >= 0.0) || r >= m) { rc = 1; break; }
            if (r >= above) { /* (a rank already selected is in place) */
                select_u64(a + above, m - above, r - above);
                above = r + 1;
            }
            uint64_t key = a[r];
            if (key == UINT64_MAX) { rc = 1; break; } /* a NaN: which one numpy keeps depends on its sort */
            if (key == neg_zero || key == pos_zero) { /* the other zero there too: likewise */
                uint64_t other = key == neg_zero ? pos_zero : neg_zero;
                for (int64_t e = 0; e < m; ++e)
                    if (a[e] == other) { rc = 1; break; }
                if (rc) break;
            }
            out[j * k + g] = from_key(key);
        }
    }
done:
    free(start);
    free(fill);
    free(keys);
    free(by_rank);
    return rc;
}
