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

/* first_come(points, size, width, low, period, keep_out) -> None
 *
 * Random sequential addition within a round: keep_out[i] = 1 unless candidate i (centre points[3i..],
 * diameter size[i] <= width) overlaps an earlier kept one: |x_i - x_j| < (size[i] + size[j]) / 2 by
 * minimum image (delta -= period round(delta / period) along an axis whose period is > 0). The kept are
 * hashed by cells at least `width` wide (whole divisions of a period), so a candidate is judged against the
 * kept in the 27 cells around its own (fewer where a period holds under 3 cells). */
typedef struct {
    int64_t cell[3];
    Py_ssize_t first; /* the first kept candidate of the cell, -1 for an empty slot */
} slot_t;

static Py_ssize_t slot_of(slot_t *slots, Py_ssize_t mask, const int64_t *cell) {
    uint64_t h = (uint64_t)cell[0] * 0x9E3779B97F4A7C15ull ^ (uint64_t)cell[1] * 0xC2B2AE3D27D4EB4Full
                 ^ (uint64_t)cell[2] * 0x165667B19E3779F9ull;
    Py_ssize_t at = (Py_ssize_t)((h ^ (h >> 29)) & (uint64_t)mask);
    while (slots[at].first >= 0 && memcmp(slots[at].cell, cell, sizeof slots[at].cell) != 0)
        at = (at + 1) & mask;
    return at;
}

static PyObject *first_come(PyObject *self, PyObject *args) {
    PyObject *objects[5];
    double width;
    if (!PyArg_ParseTuple(args, "OOdOOO", &objects[0], &objects[1], &width, &objects[2], &objects[3],
                          &objects[4]))
        return NULL;
    buffer_t b[5] = {{0}};
    slot_t *slots = NULL;
    Py_ssize_t *next = NULL;
    Py_ssize_t coordinates = take(objects[0], &b[0], "d", 8, 0, "points");
    if (coordinates < 0) goto fail;
    Py_ssize_t n = take(objects[1], &b[1], "d", 8, 0, "size");
    if (n < 0) goto fail;
    Py_ssize_t lows = take(objects[2], &b[2], "d", 8, 0, "low");
    if (lows < 0) goto fail;
    Py_ssize_t periods = take(objects[3], &b[3], "d", 8, 0, "period");
    if (periods < 0) goto fail;
    Py_ssize_t outputs = take(objects[4], &b[4], "B?", 1, 1, "keep_out");
    if (outputs < 0) goto fail;
    NEED(coordinates, 3 * n, "points");
    NEED(lows, 3, "low");
    NEED(periods, 3, "period");
    NEED(outputs, n, "keep_out");
    if (!(width > 0) || !isfinite(width)) {
        PyErr_SetString(PyExc_ValueError, "width: a positive finite number");
        goto fail;
    }
    {
        const double *points = b[0].view.buf, *size = b[1].view.buf, *low = b[2].view.buf;
        const double *period = b[3].view.buf;
        uint8_t *keep = b[4].view.buf;
        int64_t divisions[3];
        double side[3];
        for (int axis = 0; axis < 3; ++axis) {
            divisions[axis] = 0; /* 0: a closed axis, cells a little over `width` (rounding) without end */
            side[axis] = width * (1.0 + 1e-9);
            if (period[axis] > 0) {
                double whole = floor(period[axis] / side[axis]);
                divisions[axis] = whole < 1 ? 1 : (whole > 1e6 ? 1000000 : (int64_t)whole);
                side[axis] = period[axis] / (double)divisions[axis];
            }
        }
        for (Py_ssize_t i = 0; i < n; ++i)
            for (int axis = 0; axis < 3; ++axis)
                if (!isfinite(points[3 * i + axis]) || fabs(points[3 * i + axis] - low[axis]) > 1e15 * side[axis]) {
                    PyErr_Format(PyExc_ValueError, "candidate %zd: a centre not finite or far from the box", i);
                    goto fail;
                }
        Py_ssize_t capacity = 16;
        while (capacity < 2 * n) capacity <<= 1;
        slots = PyMem_Malloc(sizeof(slot_t) * (size_t)capacity);
        next = PyMem_Malloc(sizeof(Py_ssize_t) * (size_t)(n > 0 ? n : 1));
        if (!slots || !next) {
            PyErr_NoMemory();
            goto fail;
        }
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t s = 0; s < capacity; ++s) slots[s].first = -1;
        const Py_ssize_t mask = capacity - 1;
        for (Py_ssize_t i = 0; i < n; ++i) {
            const double *x = points + 3 * i;
            int64_t own[3], around[3][3];
            int counts[3];
            for (int axis = 0; axis < 3; ++axis) {
                int64_t c = (int64_t)floor((x[axis] - low[axis]) / side[axis]);
                counts[axis] = 0;
                if (divisions[axis]) {
                    c %= divisions[axis];
                    if (c < 0) c += divisions[axis];
                }
                own[axis] = c;
                for (int d = -1; d <= 1; ++d) { /* the cells around, each once */
                    int64_t v = c + d;
                    if (divisions[axis]) {
                        v %= divisions[axis];
                        if (v < 0) v += divisions[axis];
                    }
                    int seen = 0;
                    for (int e = 0; e < counts[axis]; ++e) seen |= around[axis][e] == v;
                    if (!seen) around[axis][counts[axis]++] = v;
                }
            }
            int overlaps = 0;
            for (int a = 0; a < counts[0] && !overlaps; ++a)
                for (int c = 0; c < counts[1] && !overlaps; ++c)
                    for (int e = 0; e < counts[2] && !overlaps; ++e) {
                        const int64_t cell[3] = {around[0][a], around[1][c], around[2][e]};
                        for (Py_ssize_t j = slots[slot_of(slots, mask, cell)].first; j >= 0 && !overlaps;
                             j = next[j]) {
                            double total = 0.0;
                            for (int axis = 0; axis < 3; ++axis) {
                                double delta = points[3 * j + axis] - x[axis];
                                if (period[axis] > 0) delta -= period[axis] * nearbyint(delta / period[axis]);
                                total += delta * delta;
                            }
                            overlaps = sqrt(total) < 0.5 * (size[i] + size[j]);
                        }
                    }
            keep[i] = !overlaps;
            if (!overlaps) {
                Py_ssize_t at = slot_of(slots, mask, own);
                if (slots[at].first < 0) memcpy(slots[at].cell, own, sizeof own);
                next[i] = slots[at].first;
                slots[at].first = i;
            }
        }
        Py_END_ALLOW_THREADS
    }
    PyMem_Free(slots);
    PyMem_Free(next);
    release(b, 5);
    Py_RETURN_NONE;
fail:
    PyMem_Free(slots);
    PyMem_Free(next);
    release(b, 5);
    return NULL;
}

static PyMethodDef methods[] = {
    {"occupancy_free", occupancy_free, METH_VARARGS,
     "occupancy_free(table, centres, capacity, diameters, at, octant, steps, points, size, period, inverse, "
     "single, margin, free_out): which candidates overlap no centre of the occupancy grid (1) or do (0)."},
    {"cover_marks", cover_marks, METH_VARARGS,
     "cover_marks(dead, cells, period, index, which, offsets, starts): mark each sphere's stencil of cells."},
    {"first_come", first_come, METH_VARARGS,
     "first_come(points, size, width, low, period, keep_out): keep each candidate unless it overlaps an earlier "
     "kept one."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_placing",
                                    "Compiled loops of the random source (workflow/_placing.c).", -1,
                                    methods};

PyMODINIT_FUNC PyInit__placing(void) { return PyModule_Create(&module); }
