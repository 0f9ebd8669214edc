/* msgpack requests and replies of the unit wire protocol (v2) on msgpack-c: see wire.h. */
#include "wire.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the wire carries little-endian arrays; this proxy is written for little-endian hosts"
#endif

/* ---- writing ------------------------------------------------------------------------- */

void wbuf_init(wbuf_t *w) {
    memset(w, 0, sizeof *w);
    msgpack_sbuffer_init(&w->buf);
    msgpack_packer_init(&w->pk, &w->buf, msgpack_sbuffer_write);
}

void wbuf_free(wbuf_t *w) {
    msgpack_sbuffer_destroy(&w->buf);
    memset(w, 0, sizeof *w);
}

#define PACK(w, call)                                                                    \
    do {                                                                                 \
        if (!(w)->failed && (call) != 0) (w)->failed = 1;                                \
    } while (0)

void wbuf_map(wbuf_t *w, uint32_t n) { PACK(w, msgpack_pack_map(&w->pk, n)); }

void wbuf_strn(wbuf_t *w, const char *s, size_t n) {
    PACK(w, msgpack_pack_str_with_body(&w->pk, s, n));
}

void wbuf_str(wbuf_t *w, const char *s) { wbuf_strn(w, s, strlen(s)); }

void wbuf_double(wbuf_t *w, double x) { PACK(w, msgpack_pack_double(&w->pk, x)); }

void wbuf_bin(wbuf_t *w, const void *data, size_t n) {
    PACK(w, msgpack_pack_bin_with_body(&w->pk, data, n));
}

void wbuf_raw(wbuf_t *w, const void *data, size_t n) {
    PACK(w, msgpack_sbuffer_write(&w->buf, (const char *)data, n));
}

void wbuf_nd(wbuf_t *w, const double *values, int ndim, const int64_t *dims) {
    size_t n = 1;
    for (int i = 0; i < ndim; i++) n *= (size_t)dims[i];
    /* the key order of the codec's _default: __nd__, dtype, shape, data */
    wbuf_map(w, 4);
    wbuf_str(w, "__nd__");
    PACK(w, msgpack_pack_true(&w->pk));
    wbuf_str(w, "dtype");
    wbuf_str(w, "<f8");
    wbuf_str(w, "shape");
    PACK(w, msgpack_pack_array(&w->pk, (size_t)ndim));
    for (int i = 0; i < ndim; i++) PACK(w, msgpack_pack_int64(&w->pk, dims[i]));
    wbuf_str(w, "data");
    wbuf_bin(w, values, n * sizeof(double));
}

/* ---- reading ------------------------------------------------------------------------- */

static uint64_t be(const unsigned char *b, int n) {
    uint64_t v = 0;
    for (int i = 0; i < n; i++) v = v << 8 | b[i];
    return v;
}

int wire_check(const void *data, size_t len) {
    const unsigned char *b = (const unsigned char *)data;
    size_t pos = 0;
    uint64_t need = 1; /* values still to come; each takes at least one byte */
    while (need > 0) {
        if (pos >= len) return 0;
        unsigned c = b[pos++];
        need--;
        uint64_t items = 0, body = 0;
        int head = 0; /* bytes of the length field that follows the type byte */
        if (c <= 0x7f || c >= 0xe0 || c == 0xc0 || c == 0xc2 || c == 0xc3) {
            /* fixint, nil, bool: the type byte only */
        } else if (c <= 0x8f) {
            items = 2 * (uint64_t)(c & 0x0f);
        } else if (c <= 0x9f) {
            items = c & 0x0f;
        } else if (c <= 0xbf) {
            body = c & 0x1f;
        } else if (c == 0xc1) {
            return 0; /* never used */
        } else if (c <= 0xc6) { /* bin 8/16/32 */
            head = 1 << (c - 0xc4);
        } else if (c <= 0xc9) { /* ext 8/16/32: length, type byte, data */
            head = 1 << (c - 0xc7);
            body = 1;
        } else if (c <= 0xd3) { /* float32/64, uint8..64, int8..64 */
            static const unsigned char width[] = {4, 8, 1, 2, 4, 8, 1, 2, 4, 8};
            body = width[c - 0xca];
        } else if (c <= 0xd8) { /* fixext 1..16, after its type byte */
            body = 1 + ((uint64_t)1 << (c - 0xd4));
        } else if (c <= 0xdb) { /* str 8/16/32 */
            head = 1 << (c - 0xd9);
        } else { /* array 16/32, map 16/32 */
            head = c == 0xdc || c == 0xde ? 2 : 4;
        }
        if (head) {
            if (len - pos < (size_t)head) return 0;
            uint64_t n = be(b + pos, head);
            pos += (size_t)head;
            if (c >= 0xdc) items = c >= 0xde ? 2 * n : n;
            else body += n;
        }
        if (body > len - pos) return 0;
        pos += (size_t)body;
        need += items;
        if (need > len - pos) return 0; /* more values announced than bytes left */
    }
    return pos == len;
}

int wire_parse(msgpack_unpacked *out, const void *data, size_t len) {
    size_t off = 0;
    msgpack_unpacked_init(out);
    /* the sizes announced in the frame checked against its length first: msgpack-c
     * allocates an array's or map's objects as soon as it reads the count */
    if (!wire_check(data, len)) return 0;
    /* msgpack-c nests at most MSGPACK_EMBED_STACK_SIZE (32) levels: deeper is a parse error */
    msgpack_unpack_return rc = msgpack_unpack_next(out, (const char *)data, len, &off);
    if (rc != MSGPACK_UNPACK_SUCCESS || off != len) {
        msgpack_unpacked_destroy(out);
        return 0;
    }
    return 1;
}

int wire_is_one_map(const void *data, size_t len) {
    msgpack_unpacked u;
    if (!wire_parse(&u, data, len)) return 0;
    int ok = u.data.type == MSGPACK_OBJECT_MAP;
    msgpack_unpacked_destroy(&u);
    return ok;
}

int span_eq(span_t s, const char *text) {
    size_t n = strlen(text);
    return s.n == n && memcmp(s.p, text, n) == 0;
}

int obj_str(const msgpack_object *o, span_t *out) {
    if (!o || o->type != MSGPACK_OBJECT_STR) return 0;
    out->p = o->via.str.ptr;
    out->n = o->via.str.size;
    return 1;
}

int obj_bin(const msgpack_object *o, span_t *out) {
    if (!o || o->type != MSGPACK_OBJECT_BIN) return 0;
    out->p = o->via.bin.ptr;
    out->n = o->via.bin.size;
    return 1;
}

int obj_bool(const msgpack_object *o, int *out) {
    if (!o || o->type != MSGPACK_OBJECT_BOOLEAN) return 0;
    *out = o->via.boolean ? 1 : 0;
    return 1;
}

int obj_int(const msgpack_object *o, int64_t *out) {
    if (!o) return 0;
    if (o->type == MSGPACK_OBJECT_POSITIVE_INTEGER) {
        if (o->via.u64 > (uint64_t)INT64_MAX) return 0;
        *out = (int64_t)o->via.u64;
        return 1;
    }
    if (o->type == MSGPACK_OBJECT_NEGATIVE_INTEGER) {
        *out = o->via.i64;
        return 1;
    }
    return 0;
}

int obj_is_nil(const msgpack_object *o) { return o && o->type == MSGPACK_OBJECT_NIL; }
int obj_is_map(const msgpack_object *o) { return o && o->type == MSGPACK_OBJECT_MAP; }
int obj_is_array(const msgpack_object *o) { return o && o->type == MSGPACK_OBJECT_ARRAY; }

const msgpack_object *map_get(const msgpack_object *map, const char *key) {
    if (!obj_is_map(map)) return NULL;
    for (uint32_t i = 0; i < map->via.map.size; i++) {
        span_t k;
        if (obj_str(&map->via.map.ptr[i].key, &k) && span_eq(k, key))
            return &map->via.map.ptr[i].val;
    }
    return NULL;
}

int obj_nd(const msgpack_object *o, double *out, size_t count, char *why, size_t why_n) {
    int is_nd = 0;
    span_t dtype, bytes;
    if (!obj_bool(map_get(o, "__nd__"), &is_nd) || !is_nd) {
        snprintf(why, why_n, "not an array");
        return 0;
    }
    const msgpack_object *sh = map_get(o, "shape");
    /* exactly the codec's four keys (four entries, each of the four found) */
    if (o->via.map.size != 4 || !obj_str(map_get(o, "dtype"), &dtype) || !obj_is_array(sh) ||
        !obj_bin(map_get(o, "data"), &bytes)) {
        snprintf(why, why_n, "malformed array (keys __nd__, dtype, shape, data)");
        return 0;
    }
    size_t n = 1;
    for (uint32_t i = 0; i < sh->via.array.size; i++) {
        int64_t d;
        if (!obj_int(&sh->via.array.ptr[i], &d) || d < 0) {
            snprintf(why, why_n, "malformed array shape");
            return 0;
        }
        if (d != 0 && n > SIZE_MAX / (size_t)d) {
            snprintf(why, why_n, "array shape overflows");
            return 0;
        }
        n *= (size_t)d;
    }
    if (n != count) {
        snprintf(why, why_n, "%zu values, expected %zu", n, count);
        return 0;
    }
    int f8 = span_eq(dtype, "<f8");
    size_t width = f8 || span_eq(dtype, "<i8") ? 8 : span_eq(dtype, "<i4") ? 4 : 0;
    if (width == 0) {
        snprintf(why, why_n, "dtype '%.*s' (expected <f8, <i8 or <i4)",
                 (int)(dtype.n < 16 ? dtype.n : 16), dtype.p);
        return 0;
    }
    if (bytes.n != n * width) {
        snprintf(why, why_n, "%zu data bytes for %zu values of %zu bytes", bytes.n, n, width);
        return 0;
    }
    for (size_t i = 0; i < n; i++) {
        if (f8) {
            memcpy(&out[i], bytes.p + 8 * i, 8);
        } else if (width == 8) {
            int64_t x;
            memcpy(&x, bytes.p + 8 * i, 8);
            out[i] = (double)x;
        } else {
            int32_t x;
            memcpy(&x, bytes.p + 4 * i, 4);
            out[i] = (double)x;
        }
    }
    return 1;
}

char *obj_encode(const msgpack_object *o, size_t *n) {
    wbuf_t w;
    wbuf_init(&w);
    PACK(&w, msgpack_pack_object(&w.pk, *o));
    if (w.failed) {
        wbuf_free(&w);
        return NULL;
    }
    *n = w.buf.size;
    char *data = msgpack_sbuffer_release(&w.buf);
    return data ? data : (char *)calloc(1, 1);
}
