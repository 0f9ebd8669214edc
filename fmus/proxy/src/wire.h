/* msgpack requests and replies of the unit wire protocol (v2) on top of msgpack-c
 * (Debian libmsgpack-dev: <msgpack.h>, -lmsgpackc).
 *
 * Writing: an msgpack_packer over a growable msgpack_sbuffer; the first failure (out of
 * memory) is kept in `failed` and makes the request refused before it is sent. Reading: one
 * received frame unpacked with msgpack_unpack_next into an msgpack_object tree whose strings
 * and binaries point into the frame (valid while the frame is). Arrays travel as the project's
 * codec (services/protocol/codec.py) writes them: {"__nd__": true, "dtype": "<f8",
 * "shape": [..], "data": bin}, little-endian.
 */
#ifndef BREAKWATER_WIRE_H
#define BREAKWATER_WIRE_H

#include <stddef.h>
#include <stdint.h>

#include <msgpack.h>

typedef struct {
    msgpack_sbuffer buf;
    msgpack_packer pk;
    int failed; /* out of memory */
} wbuf_t;

typedef struct {
    const char *p;
    size_t n;
} span_t;

void wbuf_init(wbuf_t *w);
void wbuf_free(wbuf_t *w);
void wbuf_map(wbuf_t *w, uint32_t n);
void wbuf_str(wbuf_t *w, const char *s);
void wbuf_strn(wbuf_t *w, const char *s, size_t n);
void wbuf_double(wbuf_t *w, double x);
void wbuf_bin(wbuf_t *w, const void *data, size_t n);
/* an already encoded value (checked with wire_is_one_value), copied as it is */
void wbuf_raw(wbuf_t *w, const void *data, size_t n);
/* an ndarray of float64 in the codec's layout */
void wbuf_nd(wbuf_t *w, const double *values, int ndim, const int64_t *dims);

/* whether `data` is exactly one msgpack value whose announced lengths and counts all fit
 * in `len` bytes (so unpacking it allocates no more than in proportion to `len`) */
int wire_check(const void *data, size_t len);
/* Unpack exactly one value from `data` into `out` (msgpack_unpacked_destroy frees it);
 * 0 on malformed, truncated or trailing bytes, or out of memory. */
int wire_parse(msgpack_unpacked *out, const void *data, size_t len);
/* whether `data` holds exactly one well-formed map */
int wire_is_one_map(const void *data, size_t len);

/* the value under the str key `key` of a map, NULL if absent or `map` is no map */
const msgpack_object *map_get(const msgpack_object *map, const char *key);
int obj_bool(const msgpack_object *o, int *out);
int obj_str(const msgpack_object *o, span_t *out);  /* a str value: its bytes */
int obj_bin(const msgpack_object *o, span_t *out);  /* a bin value: its bytes */
int obj_int(const msgpack_object *o, int64_t *out); /* an integer that fits int64 */
int obj_is_nil(const msgpack_object *o);
int obj_is_map(const msgpack_object *o);
int obj_is_array(const msgpack_object *o);
/* a codec ndarray with exactly `count` values, converted to double; error text on failure */
int obj_nd(const msgpack_object *o, double *out, size_t count, char *why, size_t why_n);
/* `o` encoded again (msgpack-c writes the shortest form, as the Python codec does);
 * malloc'ed, NULL when out of memory */
char *obj_encode(const msgpack_object *o, size_t *n);
int span_eq(span_t s, const char *text);

#endif
