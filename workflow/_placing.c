/* Compiled loops of the random source (workflow/scene/occupancy.py, live_cells.py): a walk per candidate
 * and a stencil per placed sphere, loops numpy could run only as many whole-array passes.
 *
 * Each function takes contiguous buffers of the dtypes named, checked here (kind, item size, length) and
 * its index ranges judged by the Python caller before the call (occupancy.py, live_cells.py): a buffer
 * of the wrong kind or length raises ValueError, nothing is read past a buffer's end. The arithmetic is
 * numpy's, operation for operation (minimum image by round half to even, sums in the same order, no fused
 * multiply-add: built with -ffp-contract=off), so the spheres placed are the same bit for bit as with the
 * numpy passes these replaced.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    Py_buffer view;
    int held;
} buffer_t;

static void release(buffer_t *buffers, int count) {
    for (int i = 0; i < count; ++i)
        if (buffers[i].held) PyBuffer_Release(&buffers[i].view);
}

/* Take a C-contiguous buffer of `format` items of `itemsize` bytes, at least `items` of them when
 * items >= 0 (returns its item count, or -1 with an exception set). */
static Py_ssize_t take(PyObject *object, buffer_t *buffer, const char *format, Py_ssize_t itemsize,
                       int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(object, &buffer->view, flags) < 0) return -1;
    buffer->held = 1;
    const char *given = buffer->view.format ? buffer->view.format : "B";
    if (given[0] == '<' || given[0] == '=' || given[0] == '@') ++given;
    if (buffer->view.itemsize != itemsize || strchr(format, given[0]) == NULL || given[1] != '\0') {
        PyErr_Format(PyExc_ValueError, "%s: expected items of kind %s and %zd bytes, got '%s' of %zd", name,
                     format, itemsize, buffer->view.format ? buffer->view.format : "B", buffer->view.itemsize);
        return -1;
    }
    return buffer->view.len / itemsize;
}

#define NEED(count, wanted, name)                                                              \
    if ((count) < (wanted)) {                                                                  \
        PyErr_Format(PyExc_ValueError, "%s: %zd items, at least %zd needed", name, (Py_ssize_t)(count), \
                     (Py_ssize_t)(wanted));                                                    \
        goto fail;                                                                             \
    }

/* occupancy_free(table, centres, capacity, diameters, at, octant, steps, points, size, period, inverse,
 *                single, margin, free_out) -> None
 *
 * For each candidate k (centre points[3k..3k+2], diameter size[k], in the padded grid's flat cell at[k],
 * octant[k] of its cell): free_out[k] = 0 if its own cell holds a centre or one of the cells
 * at[k] + steps[octant[k] * S + s] (s < S) holds a centre j closer than the contact distance
 * (diameters[0] when `single`, else (size[k] + diameters[j]) / 2) by minimum image, else 1. Centres are
 * stored axis by axis: centres[axis * capacity + j]. 0 <= at[k] + step < len(table) for every step
 * (checked: a stencil reaching past the table raises ValueError); the caller keeps table's entries
 * below capacity. */
static PyObject *occupancy_free(PyObject *self, PyObject *args) {
    PyObject *objects[14];
    Py_ssize_t capacity;
    int single;
    double margin;
    if (!PyArg_ParseTuple(args, "OOnOOOOOOOOpdO", &objects[0], &objects[1], &capacity, &objects[2],
                          &objects[3], &objects[4], &objects[5], &objects[6], &objects[7], &objects[8],
                          &objects[9], &single, &margin, &objects[10]))
        return NULL;
    buffer_t b[11] = {{0}};
    Py_ssize_t cells = take(objects[0], &b[0], "i", 4, 0, "table");
    if (cells < 0) goto fail;
    Py_ssize_t stored = take(objects[1], &b[1], "d", 8, 0, "centres");
    if (stored < 0) goto fail;
    Py_ssize_t placed = take(objects[2], &b[2], "d", 8, 0, "diameters");
    if (placed < 0) goto fail;
    Py_ssize_t n = take(objects[3], &b[3], "lq", 8, 0, "at");
    if (n < 0) goto fail;
    Py_ssize_t octants = take(objects[4], &b[4], "lq", 8, 0, "octant");
    if (octants < 0) goto fail;
    Py_ssize_t stepped = take(objects[5], &b[5], "lq", 8, 0, "steps");
    if (stepped < 0) goto fail;
    Py_ssize_t coordinates = take(objects[6], &b[6], "d", 8, 0, "points");
    if (coordinates < 0) goto fail;
    Py_ssize_t sized = take(objects[7], &b[7], "d", 8, 0, "size");
    if (sized < 0) goto fail;
    Py_ssize_t periods = take(objects[8], &b[8], "d", 8, 0, "period");
    if (periods < 0) goto fail;
    Py_ssize_t inverses = take(objects[9], &b[9], "d", 8, 0, "inverse");
    if (inverses < 0) goto fail;
    Py_ssize_t outputs = take(objects[10], &b[10], "B?", 1, 1, "free_out");
    if (outputs < 0) goto fail;
    NEED(stored, 3 * capacity, "centres");
    NEED(placed, capacity, "diameters");
    NEED(placed, 1, "diameters");
    NEED(octants, n, "octant");
    NEED(coordinates, 3 * n, "points");
    NEED(sized, n, "size");
    NEED(periods, 3, "period");
    NEED(inverses, 3, "inverse");
    NEED(outputs, n, "free_out");
    if (stepped % 8 != 0) {
        PyErr_SetString(PyExc_ValueError, "steps: 8 octants of equal length expected");
        goto fail;
    }
    {
        const int32_t *table = b[0].view.buf;
        const double *centres = b[1].view.buf, *diameters = b[2].view.buf;
        const int64_t *at = b[3].view.buf, *octant = b[4].view.buf, *steps = b[5].view.buf;
        const double *points = b[6].view.buf, *size = b[7].view.buf;
        const double *period = b[8].view.buf, *inverse = b[9].view.buf;
        uint8_t *free_out = b[10].view.buf;
        const Py_ssize_t per = stepped / 8;
        const double *axis_at[3] = {centres, centres + capacity, centres + 2 * capacity};
        int64_t lowest = 0, highest = 0; /* the stencil's reach in the flat grid (the own cell: 0) */
        for (Py_ssize_t s = 0; s < stepped; ++s) {
            if (steps[s] < lowest) lowest = steps[s];
            if (steps[s] > highest) highest = steps[s];
        }
        for (Py_ssize_t k = 0; k < n; ++k) {
            if (at[k] + lowest < 0 || at[k] + highest >= cells || octant[k] < 0 || octant[k] > 7) {
                PyErr_Format(PyExc_ValueError, "candidate %zd: cell %lld or octant %lld out of range", k,
                             (long long)at[k], (long long)octant[k]);
                goto fail;
            }
        }
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t k = 0; k < n; ++k) {
            uint8_t is_free = table[at[k]] < 0; /* a centre in its own cell is closer than the diagonal */
            const int64_t *row = steps + octant[k] * per;
            const double *x = points + 3 * k;
            for (Py_ssize_t s = 0; is_free && s < per; ++s) {
                const int32_t j = table[at[k] + row[s]];
                if (j < 0) continue;
                double total = 0.0;
                for (int axis = 0; axis < 3; ++axis) {
                    double delta = axis_at[axis][j] - x[axis];
                    if (inverse[axis] != 0.0) delta -= period[axis] * nearbyint(delta * inverse[axis]);
                    total += delta * delta;
                }
                const double contact = single ? diameters[0] : 0.5 * (size[k] + diameters[j]);
                if (total < contact * contact * margin) is_free = 0;
            }
            free_out[k] = is_free;
        }
        Py_END_ALLOW_THREADS
    }
    release(b, 11);
    Py_RETURN_NONE;
fail:
    release(b, 11);
    return NULL;
}


/* cover_marks(dead, cells, period, index, which, offsets, starts) -> None
 *
 * For each sphere k (in the cell index[3k..3k+2] of a grid of cells[0] x cells[1] x cells[2], x slowest),
 * dead[flat(index[k] + o)] = 1 for every offset o of its stencil which[k] (offsets[3 starts[s] ..
 * 3 starts[s + 1]]): wrapped along an axis whose period is > 0, dropped past the faces of the others. */
static PyObject *cover_marks(PyObject *self, PyObject *args) {
    PyObject *objects[7];
    if (!PyArg_ParseTuple(args, "OOOOOOO", &objects[0], &objects[1], &objects[2], &objects[3], &objects[4],
                          &objects[5], &objects[6]))
        return NULL;
    buffer_t b[7] = {{0}};
    Py_ssize_t total = take(objects[0], &b[0], "B?", 1, 1, "dead");
    if (total < 0) goto fail;
    Py_ssize_t axes = take(objects[1], &b[1], "lq", 8, 0, "cells");
    if (axes < 0) goto fail;
    Py_ssize_t periods = take(objects[2], &b[2], "d", 8, 0, "period");
    if (periods < 0) goto fail;
    Py_ssize_t indices = take(objects[3], &b[3], "lq", 8, 0, "index");
    if (indices < 0) goto fail;
    Py_ssize_t n = take(objects[4], &b[4], "lq", 8, 0, "which");
    if (n < 0) goto fail;
    Py_ssize_t offsets_given = take(objects[5], &b[5], "lq", 8, 0, "offsets");
    if (offsets_given < 0) goto fail;
    Py_ssize_t bounds = take(objects[6], &b[6], "lq", 8, 0, "starts");
    if (bounds < 0) goto fail;
    NEED(axes, 3, "cells");
    NEED(periods, 3, "period");
    NEED(indices, 3 * n, "index");
    NEED(bounds, 1, "starts");
    {
        const int64_t *cells = b[1].view.buf, *index = b[3].view.buf, *which = b[4].view.buf;
        const int64_t *offsets = b[5].view.buf, *starts = b[6].view.buf;
        const double *period = b[2].view.buf;
        uint8_t *dead = b[0].view.buf;
        const Py_ssize_t stencils = bounds - 1;
        if (cells[0] < 1 || cells[1] < 1 || cells[2] < 1 || cells[0] * cells[1] * cells[2] != total) {
            PyErr_SetString(PyExc_ValueError, "cells: their product must be the length of dead");
            goto fail;
        }
        for (Py_ssize_t s = 0; s < stencils; ++s)
            if (starts[s] < 0 || starts[s + 1] < starts[s] || 3 * starts[s + 1] > offsets_given) {
                PyErr_Format(PyExc_ValueError, "starts: stencil %zd out of the offsets' range", s);
                goto fail;
            }
        for (Py_ssize_t k = 0; k < n; ++k) {
            int inside = which[k] >= 0 && which[k] < stencils;
            for (int axis = 0; axis < 3; ++axis)
                inside = inside && index[3 * k + axis] >= 0 && index[3 * k + axis] < cells[axis];
            if (!inside) {
                PyErr_Format(PyExc_ValueError, "sphere %zd: its cell or stencil out of range", k);
                goto fail;
            }
        }
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t k = 0; k < n; ++k) {
            const int64_t *here = index + 3 * k;
            for (int64_t o = starts[which[k]]; o < starts[which[k] + 1]; ++o) {
                int64_t flat = 0;
                int keep = 1;
                for (int axis = 0; axis < 3 && keep; ++axis) {
                    int64_t c = here[axis] + offsets[3 * o + axis];
                    if (period[axis] > 0) {
                        c %= cells[axis];
                        if (c < 0) c += cells[axis];
                    } else if (c < 0 || c >= cells[axis]) {
                        keep = 0;
                    }
                    flat = flat * cells[axis] + c;
                }
                if (keep) dead[flat] = 1;
            }
        }
        Py_END_ALLOW_THREADS
    }
    release(b, 7);
    Py_RETURN_NONE;
fail:
    release(b, 7);
    return NULL;
}

/* A hash of cells holding spheres (workflow/scene/cell_hash.py owns its arrays; these two functions read and
 * extend them): cells of side[axis] from low, wrapped into divisions[axis] cells along a periodic axis
 * (divisions 0: a closed axis, cells without end); slot_cell (H x 3) and slot_first (H, -1 empty) an open-
 * addressed table of the cells holding a sphere, H a power of 2; next[j] the next sphere of j's cell (-1
 * last); spheres (capacity x 4: centre and diameter, one cache line). A sphere of diameter d overlaps a stored one j when
 * |x - x_j|^2 < ((d + d_j) / 2)^2 margin by minimum image (delta -= period nearbyint(delta inverse) along a
 * periodic axis); a candidate is judged against the spheres of the cells within its reach
 * (d + largest) / 2 along each axis (cells of largest / k: about 2 k + 1 a side, each once). */
typedef struct {
    int64_t *slot_cell, *slot_first, *next;
    double *spheres;
    Py_ssize_t slots, capacity;
    double low[3], side[3], period[3], inverse[3];
    int64_t divisions[3];
    double margin;
    double largest;
    int64_t cells[3]; /* dense: cells per axis (slot = the cell's flat index, x slowest); 0: hashed */
    int dense;
} cell_hash_t;

/* c modulo wrap in [0, wrap) (c itself where wrap is 0); the division only for a cell outside the first
 * period (an integer division costs more than the rest of a look-up's cell arithmetic). */
static inline int64_t wrapped(int64_t c, int64_t wrap) {
    if (!wrap || (c >= 0 && c < wrap)) return c;
    c %= wrap;
    return c < 0 ? c + wrap : c;
}

static void cell_of(const cell_hash_t *h, const double *x, int64_t *cell) {
    for (int axis = 0; axis < 3; ++axis) {
        int64_t c = (int64_t)floor((x[axis] - h->low[axis]) / h->side[axis]);
        c = wrapped(c, h->divisions[axis]);
        cell[axis] = c;
    }
}

/* The slot of a cell: its flat index in a dense table (-1 outside it), or its place in the hashed one. */
static Py_ssize_t hash_slot(const cell_hash_t *h, const int64_t *cell) {
    if (h->dense) {
        Py_ssize_t flat = 0;
        for (int axis = 0; axis < 3; ++axis) {
            if (cell[axis] < 0 || cell[axis] >= h->cells[axis]) return -1;
            flat = flat * h->cells[axis] + cell[axis];
        }
        return flat;
    }
    uint64_t k = (uint64_t)cell[0] * 0x9E3779B97F4A7C15ull ^ (uint64_t)cell[1] * 0xC2B2AE3D27D4EB4Full
                 ^ (uint64_t)cell[2] * 0x165667B19E3779F9ull;
    Py_ssize_t at = (Py_ssize_t)((k ^ (k >> 29)) & (uint64_t)(h->slots - 1));
    while (h->slot_first[at] >= 0 && memcmp(h->slot_cell + 3 * at, cell, 3 * sizeof(int64_t)) != 0)
        at = (at + 1) & (h->slots - 1);
    return at;
}

#define SPAN_MAX 16 /* cells per axis a candidate's reach may span (2 k + 2 at k cells a diameter) */

/* Call visit(context, j) for each stored sphere j of the cells within `reach` of x along each axis, each
 * cell once, nearest first (the own cell, then outwards, the nearer side of x first; the cells by the sum
 * of their ranks along the axes), until a call returns non-zero; returns that value, or 0. */
typedef int (*visit_t)(void *context, const cell_hash_t *h, int64_t j);

static int each_near(const cell_hash_t *h, const double *x, double reach, visit_t visit, void *context) {
    int64_t around[3][SPAN_MAX];
    int counts[3];
    for (int axis = 0; axis < 3; ++axis) {
        const double at = (x[axis] - h->low[axis]) / h->side[axis];
        const int64_t lo = (int64_t)floor(at - reach / h->side[axis]);
        const int64_t hi = (int64_t)floor(at + reach / h->side[axis]);
        const int64_t own = (int64_t)floor(at), wrap = h->divisions[axis];
        const int all = wrap && hi - lo + 1 >= wrap; /* the reach spans the period: every cell once */
        const int64_t first = all ? own - (wrap - 1) / 2 : lo, last = all ? first + wrap - 1 : hi;
        const int upper = at - (double)own >= 0.5;
        counts[axis] = 0;
        for (int64_t step = 0; counts[axis] < SPAN_MAX; ++step) {
            const int64_t near = upper ? own + step : own - step, far = upper ? own - step : own + step;
            const int in_near = near >= first && near <= last, in_far = step && far >= first && far <= last;
            if (!in_near && !in_far) break;
            for (int side = 0; side < 2 && counts[axis] < SPAN_MAX; ++side) {
                if (!(side ? in_far : in_near)) continue;
                around[axis][counts[axis]++] = wrapped(side ? far : near, wrap);
            }
        }
    }
    for (int rank = 0; rank <= counts[0] + counts[1] + counts[2] - 3; ++rank)
        for (int a = 0; a < counts[0] && a <= rank; ++a)
            for (int b = 0; b < counts[1] && a + b <= rank; ++b) {
                const int c = rank - a - b;
                if (c >= counts[2]) continue;
                const int64_t cell[3] = {around[0][a], around[1][b], around[2][c]};
                const Py_ssize_t slot = hash_slot(h, cell);
                for (int64_t j = slot < 0 ? -1 : h->slot_first[slot]; j >= 0; j = h->next[j]) {
                    const int stop = visit(context, h, j);
                    if (stop) return stop;
                }
            }
    return 0;
}

/* |x - x_j|^2 by minimum image: delta -= period nearbyint(delta / period) (`by_division`, numpy's
 * pair_distance) or nearbyint(delta inverse) (the occupancy grid's), the axes summed in order. */
static double squared_distance(const cell_hash_t *h, int64_t j, const double *x, int by_division) {
    double total = 0.0;
    for (int axis = 0; axis < 3; ++axis) {
        double delta = h->spheres[4 * j + axis] - x[axis];
        if (h->period[axis] > 0)
            delta -= h->period[axis] * nearbyint(by_division ? delta / h->period[axis] : delta * h->inverse[axis]);
        total += delta * delta;
    }
    return total;
}

/* Store sphere `index` (centre x, diameter d) in its cell (the caller judged the capacity and the cell). */
static void hash_store(cell_hash_t *h, Py_ssize_t index, const double *x, double d) {
    int64_t cell[3];
    cell_of(h, x, cell);
    const Py_ssize_t at = hash_slot(h, cell);
    if (!h->dense && h->slot_first[at] < 0) memcpy(h->slot_cell + 3 * at, cell, sizeof cell);
    memcpy(h->spheres + 4 * index, x, 3 * sizeof(double));
    h->spheres[4 * index + 3] = d;
    h->next[index] = h->slot_first[at];
    h->slot_first[at] = index;
}

typedef struct {
    const double *x;
    double d;
} overlap_query_t;

static int overlaps_one(void *context, const cell_hash_t *h, int64_t j) {
    const overlap_query_t *q = context;
    const double contact = 0.5 * (q->d + h->spheres[4 * j + 3]);
    return squared_distance(h, j, q->x, 0) < contact * contact * h->margin;
}

/* Whether a sphere at x of diameter d (at most the largest stored) overlaps a stored one: the cells within
 * its reach (d + largest) / 2, nearest first, stopping at the first overlap. */
static int hash_overlaps(const cell_hash_t *h, const double *x, double d) {
    overlap_query_t query = {x, d};
    return each_near(h, x, 0.5 * (d + h->largest) * (1.0 + 1e-9), overlaps_one, &query);
}

/* Parse (slot_cell, slot_first, next, spheres, geometry, margin) into h; geometry: 19 doubles
 * low[3], side[3], period[3], inverse[3], divisions[3], cells[3] (all 0: hashed; else a dense table of
 * cells[0] cells[1] cells[2] slots, the cells from low on, none below it), largest (the largest diameter
 * stored or queried; the side at least largest / 4). */
static int hash_take(PyObject **objects, buffer_t *b, double margin, cell_hash_t *h) {
    Py_ssize_t cells = take(objects[0], &b[0], "lq", 8, 1, "slot_cell");
    if (cells < 0) return -1;
    Py_ssize_t firsts = take(objects[1], &b[1], "lq", 8, 1, "slot_first");
    if (firsts < 0) return -1;
    Py_ssize_t nexts = take(objects[2], &b[2], "lq", 8, 1, "next");
    if (nexts < 0) return -1;
    Py_ssize_t stored = take(objects[3], &b[3], "d", 8, 1, "spheres");
    if (stored < 0) return -1;
    Py_ssize_t numbers = take(objects[4], &b[4], "d", 8, 0, "geometry");
    if (numbers < 0) return -1;
    const double *g = b[4].view.buf;
    h->dense = numbers == 19 && g[15] > 0;
    double dense_slots = 1.0;
    for (int axis = 0; axis < 3 && numbers == 19; ++axis) {
        if (!(g[15 + axis] >= 0) || g[15 + axis] > 1e9 || g[15 + axis] != floor(g[15 + axis])
            || (g[15 + axis] > 0) != h->dense) {
            PyErr_SetString(PyExc_ValueError, "cell hash: whole cells per axis, all 0 or all positive");
            return -1;
        }
        h->cells[axis] = (int64_t)g[15 + axis];
        dense_slots *= g[15 + axis];
    }
    if (numbers != 19 || stored != 4 * nexts
        || (h->dense ? dense_slots != (double)firsts
                     : (firsts < 1 || (firsts & (firsts - 1)) != 0 || cells != 3 * firsts))) {
        PyErr_SetString(PyExc_ValueError, "cell hash: slot_first (H, a power of 2, with slot_cell H x 3; or "
                                          "the dense cells), next (C), spheres (C x 4), "
                                          "geometry (19) expected");
        return -1;
    }
    h->slot_cell = b[0].view.buf;
    h->slot_first = b[1].view.buf;
    h->next = b[2].view.buf;
    h->spheres = b[3].view.buf;
    h->slots = firsts;
    h->capacity = nexts;
    h->margin = margin;
    for (int axis = 0; axis < 3; ++axis) {
        h->low[axis] = g[axis];
        h->side[axis] = g[3 + axis];
        h->period[axis] = g[6 + axis];
        h->inverse[axis] = g[9 + axis];
        const double divisions = g[12 + axis];
        if (!(h->side[axis] > 0) || !isfinite(h->side[axis]) || !isfinite(h->low[axis]) || !(divisions >= 0)
            || divisions > 1e9 || divisions != floor(divisions)) {
            PyErr_SetString(PyExc_ValueError, "cell hash: a positive finite side and whole divisions per axis");
            return -1;
        }
        h->divisions[axis] = (int64_t)divisions;
    }
    h->largest = g[18];
    for (int axis = 0; axis < 3; ++axis)
        if (!(h->largest > 0) || !(h->side[axis] * 4.0 * (1.0 + 1e-6) >= h->largest)) {
            PyErr_SetString(PyExc_ValueError, "cell hash: a largest diameter > 0 and at most 4 cells wide");
            return -1;
        }
    return 0;
}

static int hash_points_usable(const cell_hash_t *h, const double *points, const double *size, Py_ssize_t n) {
    for (Py_ssize_t k = 0; k < n; ++k) {
        if (!(size[k] >= 0) || size[k] > h->largest) {
            PyErr_Format(PyExc_ValueError, "sphere %zd: a diameter from 0 to the table's largest", k);
            return 0;
        }
        for (int axis = 0; axis < 3; ++axis) {
            const double x = points[3 * k + axis];
            if (!isfinite(x) || fabs(x - h->low[axis]) > 1e15 * h->side[axis]) {
                PyErr_Format(PyExc_ValueError, "sphere %zd: a centre not finite or far from the box", k);
                return 0;
            }
        }
    }
    return 1;
}

/* hash_clashes(slot_cell, slot_first, next, spheres, geometry, margin, points, size, clash)
 * -> None: clash[k] = 1 where candidate k overlaps a stored sphere (those already 1 are not judged). */
static PyObject *hash_clashes(PyObject *self, PyObject *args) {
    PyObject *objects[9];
    double margin;
    if (!PyArg_ParseTuple(args, "OOOOOdOOO", &objects[0], &objects[1], &objects[2], &objects[3], &objects[4],
                          &margin, &objects[6], &objects[7], &objects[8]))
        return NULL;
    buffer_t b[9] = {{0}};
    cell_hash_t h;
    if (hash_take(objects, b, margin, &h) < 0) goto fail;
    Py_ssize_t coordinates = take(objects[6], &b[6], "d", 8, 0, "points");
    if (coordinates < 0) goto fail;
    Py_ssize_t n = take(objects[7], &b[7], "d", 8, 0, "size");
    if (n < 0) goto fail;
    Py_ssize_t flags = take(objects[8], &b[8], "B?", 1, 1, "clash");
    if (flags < 0) goto fail;
    NEED(coordinates, 3 * n, "points");
    NEED(flags, n, "clash");
    {
        const double *points = b[6].view.buf, *size = b[7].view.buf;
        uint8_t *clash = b[8].view.buf;
        if (!hash_points_usable(&h, points, size, n)) goto fail;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t k = 0; k < n; ++k)
            if (!clash[k]) clash[k] = (uint8_t)hash_overlaps(&h, points + 3 * k, size[k]);
        Py_END_ALLOW_THREADS
    }
    release(b, 9);
    Py_RETURN_NONE;
fail:
    release(b, 9);
    return NULL;
}

/* hash_insert(slot_cell, slot_first, next, spheres, geometry, margin, count, points, size,
 * only_free, kept) -> the new count: the spheres stored from index count on, in order; with only_free,
 * each only if it overlaps no sphere stored before it (those of this call included: random sequential
 * addition within a round), kept[k] saying which. Refused (ValueError, nothing stored) past capacity or
 * with half the slots taken. */
static PyObject *hash_insert(PyObject *self, PyObject *args) {
    PyObject *objects[9];
    double margin;
    Py_ssize_t count;
    int only_free;
    if (!PyArg_ParseTuple(args, "OOOOOdnOOpO", &objects[0], &objects[1], &objects[2], &objects[3],
                          &objects[4], &margin, &count, &objects[6], &objects[7], &only_free, &objects[8]))
        return NULL;
    buffer_t b[9] = {{0}};
    cell_hash_t h;
    if (hash_take(objects, b, margin, &h) < 0) goto fail;
    Py_ssize_t coordinates = take(objects[6], &b[6], "d", 8, 0, "points");
    if (coordinates < 0) goto fail;
    Py_ssize_t n = take(objects[7], &b[7], "d", 8, 0, "size");
    if (n < 0) goto fail;
    Py_ssize_t flags = take(objects[8], &b[8], "B?", 1, 1, "kept");
    if (flags < 0) goto fail;
    NEED(coordinates, 3 * n, "points");
    NEED(flags, n, "kept");
    if (count < 0 || count + n > h.capacity || (!h.dense && 2 * (count + n) > h.slots)) {
        PyErr_Format(PyExc_ValueError, "cell hash: %zd spheres stored and %zd more exceed its capacity %zd "
                     "(or half its %zd slots)", count, n, h.capacity, h.slots);
        goto fail;
    }
    {
        const double *points = b[6].view.buf, *size = b[7].view.buf;
        uint8_t *kept = b[8].view.buf;
        if (!hash_points_usable(&h, points, size, n)) goto fail;
        for (Py_ssize_t k = 0; k < n && h.dense; ++k) {
            int64_t cell[3];
            cell_of(&h, points + 3 * k, cell);
            if (hash_slot(&h, cell) < 0) {
                PyErr_Format(PyExc_ValueError, "sphere %zd: a centre outside the cells of the table", k);
                goto fail;
            }
        }
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t k = 0; k < n; ++k) {
            const double *x = points + 3 * k;
            kept[k] = !(only_free && hash_overlaps(&h, x, size[k]));
            if (!kept[k]) continue;
            hash_store(&h, count++, x, size[k]);
        }
        Py_END_ALLOW_THREADS
    }
    release(b, 9);
    return PyLong_FromSsize_t(count);
fail:
    release(b, 9);
    return NULL;
}

typedef struct {
    const double *x;
    double d, tolerance;
    int64_t id;
    const int64_t *held_ids;
    const double *held_tol;
    int64_t *pair_i, *pair_j;
    double *pair_gap;
    Py_ssize_t *found, max_pairs;
} pair_query_t;

static int pairs_one(void *context, const cell_hash_t *h, int64_t j) {
    pair_query_t *q = context;
    const double contact = 0.5 * (q->d + h->spheres[4 * j + 3]);
    const double gap = sqrt(squared_distance(h, j, q->x, 1)) - contact;
    const double allowed = q->tolerance < q->held_tol[j] ? q->tolerance : q->held_tol[j];
    if (gap < -allowed * contact) {
        q->pair_i[*q->found] = q->id;
        q->pair_j[*q->found] = q->held_ids[j];
        q->pair_gap[*q->found] = gap;
        ++*q->found;
    }
    return *q->found >= q->max_pairs;
}

/* hash_pairs(slot_cell, slot_first, next, spheres, geometry, stored_ids, stored_tolerance, count, points,
 *            size, ids, tolerance, scale, insert, max_pairs, out_i, out_j, out_gap) -> (pairs, count)
 *
 * The overlap check's search: for each sphere k (centre points[3k..], diameter size[k], global id ids[k],
 * tolerance tolerance[k]), every stored sphere j closer than the pair's allowance, gap =
 * |x_k - x_j| - (d_k + d_j) / 2 < -min(tol_k, tol_j) (d_k + d_j) / 2 (minimum image by delta -= period
 * nearbyint(delta / period), as numpy's pair_distance), written as (ids[k], stored_ids[j], gap) until
 * max_pairs are found (then the search stops); with `insert`, k is stored after it is judged (a class's
 * own pairs, each once). `scale` (>= 1) widens the reach for a negative tolerance (a clearance): the
 * table's largest is then scale times the largest diameter. Returns the pairs found and the new count. */
static PyObject *hash_pairs(PyObject *self, PyObject *args) {
    PyObject *objects[16];
    Py_ssize_t count, max_pairs;
    double scale;
    int insert;
    if (!PyArg_ParseTuple(args, "OOOOOOOnOOOOdpnOOO", &objects[0], &objects[1], &objects[2], &objects[3],
                          &objects[4], &objects[5], &objects[6], &count, &objects[7], &objects[8], &objects[9],
                          &objects[10], &scale, &insert, &max_pairs, &objects[11], &objects[12], &objects[13]))
        return NULL;
    buffer_t b[14] = {{0}};
    cell_hash_t h;
    if (hash_take(objects, b, 1.0, &h) < 0) goto fail;
    Py_ssize_t stored_ids = take(objects[5], &b[5], "lq", 8, 1, "stored_ids");
    if (stored_ids < 0) goto fail;
    Py_ssize_t stored_tol = take(objects[6], &b[6], "d", 8, 1, "stored_tolerance");
    if (stored_tol < 0) goto fail;
    Py_ssize_t coordinates = take(objects[7], &b[7], "d", 8, 0, "points");
    if (coordinates < 0) goto fail;
    Py_ssize_t n = take(objects[8], &b[8], "d", 8, 0, "size");
    if (n < 0) goto fail;
    Py_ssize_t given_ids = take(objects[9], &b[9], "lq", 8, 0, "ids");
    if (given_ids < 0) goto fail;
    Py_ssize_t given_tol = take(objects[10], &b[10], "d", 8, 0, "tolerance");
    if (given_tol < 0) goto fail;
    Py_ssize_t out_i = take(objects[11], &b[11], "lq", 8, 1, "out_i");
    if (out_i < 0) goto fail;
    Py_ssize_t out_j = take(objects[12], &b[12], "lq", 8, 1, "out_j");
    if (out_j < 0) goto fail;
    Py_ssize_t out_gap = take(objects[13], &b[13], "d", 8, 1, "out_gap");
    if (out_gap < 0) goto fail;
    NEED(stored_ids, h.capacity, "stored_ids");
    NEED(stored_tol, h.capacity, "stored_tolerance");
    NEED(coordinates, 3 * n, "points");
    NEED(given_ids, n, "ids");
    NEED(given_tol, n, "tolerance");
    NEED(out_i, max_pairs, "out_i");
    NEED(out_j, max_pairs, "out_j");
    NEED(out_gap, max_pairs, "out_gap");
    if (!(scale >= 1.0) || !isfinite(scale) || max_pairs < 1 || count < 0 || count > h.capacity
        || (insert && (count + n > h.capacity || (!h.dense && 2 * (count + n) > h.slots)))) {
        PyErr_SetString(PyExc_ValueError, "hash_pairs: scale >= 1, max_pairs >= 1 and the spheres within capacity");
        goto fail;
    }
    {
        const double *points = b[7].view.buf, *size = b[8].view.buf, *tolerance = b[10].view.buf;
        const int64_t *ids = b[9].view.buf;
        int64_t *held_ids = b[5].view.buf, *pair_i = b[11].view.buf, *pair_j = b[12].view.buf;
        double *held_tol = b[6].view.buf, *pair_gap = b[13].view.buf;
        double *scaled = PyMem_Malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
        if (!scaled) {
            PyErr_NoMemory();
            goto fail;
        }
        for (Py_ssize_t k = 0; k < n; ++k) scaled[k] = size[k] * scale;
        if (!hash_points_usable(&h, points, scaled, n)) {
            PyMem_Free(scaled);
            goto fail;
        }
        for (Py_ssize_t k = 0; k < n && h.dense && insert; ++k) {
            int64_t cell[3];
            cell_of(&h, points + 3 * k, cell);
            if (hash_slot(&h, cell) < 0) {
                PyMem_Free(scaled);
                PyErr_Format(PyExc_ValueError, "sphere %zd: a centre outside the cells of the table", k);
                goto fail;
            }
        }
        Py_ssize_t found = 0;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t k = 0; k < n && found < max_pairs; ++k) {
            const double *x = points + 3 * k;
            pair_query_t query = {x, size[k], tolerance[k], ids[k], held_ids, held_tol, pair_i, pair_j, pair_gap,
                                  &found, max_pairs};
            each_near(&h, x, 0.5 * (scaled[k] + h.largest) * (1.0 + 1e-9), pairs_one, &query);
            if (insert) {
                held_ids[count] = ids[k];
                held_tol[count] = tolerance[k];
                hash_store(&h, count++, x, size[k]);
            }
        }
        Py_END_ALLOW_THREADS
        PyMem_Free(scaled);
        release(b, 14);
        return Py_BuildValue("nn", found, count);
    }
fail:
    release(b, 14);
    return NULL;
}

static PyMethodDef methods[] = {
    {"occupancy_free", occupancy_free, METH_VARARGS,
     "occupancy_free(table, centres, capacity, diameters, at, octant, steps, points, size, period, inverse, "
     "single, margin, free_out): which candidates overlap no centre of the occupancy grid (1) or do (0)."},
    {"cover_marks", cover_marks, METH_VARARGS,
     "cover_marks(dead, cells, period, index, which, offsets, starts): mark each sphere's stencil of cells."},
    {"hash_clashes", hash_clashes, METH_VARARGS,
     "hash_clashes(slot_cell, slot_first, next, spheres, geometry, margin, points, size, clash): "
     "mark the candidates that overlap a sphere of the cell hash."},
    {"hash_insert", hash_insert, METH_VARARGS,
     "hash_insert(slot_cell, slot_first, next, spheres, geometry, margin, count, points, size, "
     "only_free, kept) -> count: store spheres in the cell hash (with only_free, those that overlap none)."},
    {"hash_pairs", hash_pairs, METH_VARARGS,
     "hash_pairs(slot_cell, slot_first, next, spheres, geometry, stored_ids, stored_tolerance, count, points, "
     "size, ids, tolerance, scale, insert, max_pairs, out_i, out_j, out_gap) -> (pairs, count): the stored "
     "spheres each overlaps, beyond the pair's tolerance."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_placing",
                                    "Compiled loops of the random source (workflow/_placing.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__placing(void) { return PyModule_Create(&module); }
