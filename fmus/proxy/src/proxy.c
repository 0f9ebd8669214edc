/* breakwater-cosim proxy FMU: an FMI 2.0 co-simulation FMU that runs no solver of its own.
 *
 * Every FMI call is forwarded to a unit served over ZeroMQ (`python -m services.fluid|dda`),
 * in the unit wire protocol v2: ping and setup (with the scenario carried in resources/) at
 * fmi2ExitInitializationMode, step at fmi2DoStep, save/restore for fmi2GetFMUstate /
 * fmi2SetFMUstate, contacts when the `contacts` String is read, close at fmi2Terminate.
 * The lease a v2 service returns from setup is sent with every later request (a service
 * that returns none is served the same requests without it). ZeroMQ CURVE is used when keys
 * are given: the `keys_dir` parameter, else resources/keys (client.key_secret and
 * server.key in pyzmq's certificate format, z85 keys).
 *
 * Nothing waits forever: every request has a timeout (parameters timeout_s and
 * setup_timeout_s); a service that does not answer makes the call return fmi2Error with the
 * reason logged (category logStatusError) and kept in the `last_error` String. A REQ socket
 * that timed out is closed and a fresh one connected for the next request.
 *
 * Variables (value references are written by fmus/proxy/build.py into resources/proxy.conf and
 * modelDescription.xml alike): the ports as indexed Reals (`pose[0]`..), parameters
 * timeout_s, setup_timeout_s, endpoint, keys_dir; last_error; contacts (DDA unit).
 */
#include <errno.h>
#include <limits.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <zmq.h>

#include "fmi2Functions.h"
#include "wire.h"

#define MAX_PORTS 16
#define MAX_DIMS 8
#define STATE_MAGIC "BWPROXY1"

typedef struct {
    char name[64];
    int is_input;
    fmi2ValueReference vr0;
    size_t n;
    int ndim;
    int64_t dims[MAX_DIMS];
} port_t;

enum { PH_INSTANTIATED, PH_INIT, PH_STEPPING, PH_TERMINATED, PH_BROKEN };

typedef struct {
    const fmi2CallbackFunctions *cb;
    char *instance;
    int logging;
    char resources[PATH_MAX];
    char guid[128];
    char unit[32];
    port_t ports[MAX_PORTS];
    int nports;
    size_t nreals;      /* port values: value references 0 .. nreals-1 */
    double *reals;
    double *initial;    /* outputs at the start, computed when the FMU was built */
    fmi2ValueReference vr_timeout, vr_setup_timeout, vr_endpoint, vr_keys, vr_error,
        vr_contacts;
    int has_contacts;
    double timeout_s, setup_timeout_s, default_timeout_s, default_setup_timeout_s;
    char *endpoint, *default_endpoint, *keys_dir;
    char *scenario;
    size_t scenario_len;
    unsigned char *options;
    size_t options_len;
    void *ctx, *sock;
    char lease[80];
    int phase;
    double time;
    char *last_error;
    char *contacts_b64;
    int contacts_fresh;
    int curve;
    char server_key[41], public_key[41], secret_key[41];
    zmq_msg_t reply;    /* the last reply's frame ... */
    int reply_open;
    msgpack_unpacked doc; /* ... and its values, which point into it */
    int doc_open;
} proxy_t;

typedef struct {
    char magic[8];
    size_t nreals, nbytes;
    double *reals;
    unsigned char *bytes;
} pstate_t;

/* ---- small helpers ------------------------------------------------------------------- */

static char *dup_str(const char *s) {
    size_t n = strlen(s);
    char *p = (char *)malloc(n + 1);
    if (p) memcpy(p, s, n + 1);
    return p;
}

static void set_str(char **dst, const char *s) {
    char *p = dup_str(s ? s : "");
    if (!p) return;
    free(*dst);
    *dst = p;
}

static void logmsg(proxy_t *p, fmi2Status st, const char *category, const char *fmt, ...) {
    char msg[4096], esc[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (st >= fmi2Error) set_str(&p->last_error, msg);
    if (!p->cb || !p->cb->logger || (st < fmi2Warning && !p->logging)) return;
    /* the logger formats like printf: pass the text with its '%' doubled */
    size_t j = 0;
    for (size_t i = 0; msg[i] && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = 0;
    p->cb->logger(p->cb->componentEnvironment, p->instance, st, category, esc);
}

#define FAIL(p, ...) (logmsg((p), fmi2Error, "logStatusError", __VA_ARGS__), fmi2Error)
#define FAIL0(p, ...) (logmsg((p), fmi2Error, "logStatusError", __VA_ARGS__), 0)

static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    char *buf = NULL;
    size_t n = 0, cap = 0, got;
    char chunk[65536];
    while ((got = fread(chunk, 1, sizeof chunk, f)) > 0) {
        if (n + got + 1 > cap) {
            cap = (n + got + 1) * 2;
            char *q = (char *)realloc(buf, cap);
            if (!q) {
                free(buf);
                fclose(f);
                return NULL;
            }
            buf = q;
        }
        memcpy(buf + n, chunk, got);
        n += got;
    }
    fclose(f);
    if (!buf) buf = (char *)calloc(1, 1);
    else buf[n] = 0;
    if (len) *len = n;
    return buf;
}

/* file:///a/b%20c/resources -> /a/b c/resources */
static int uri_to_path(const char *uri, char *out, size_t n) {
    const char *s = uri;
    if (strncmp(s, "file://", 7) == 0) {
        s += 7;
        if (*s != '/') { /* file://host/path: only localhost */
            if (strncmp(s, "localhost/", 10) != 0) return 0;
            s += 9;
        }
    } else if (strncmp(s, "file:", 5) == 0) {
        s += 5;
    }
    size_t j = 0;
    for (size_t i = 0; s[i] && j + 1 < n; i++) {
        if (s[i] == '%' && s[i + 1] && s[i + 2]) {
            char hex[3] = {s[i + 1], s[i + 2], 0};
            out[j++] = (char)strtol(hex, NULL, 16);
            i += 2;
        } else {
            out[j++] = s[i];
        }
    }
    out[j] = 0;
    while (j > 1 && out[j - 1] == '/') out[--j] = 0;
    return j > 0;
}

static void res_path(const proxy_t *p, const char *name, char *out, size_t n) {
    snprintf(out, n, "%s/%s", p->resources, name);
}

static const char B64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

static char *base64(const unsigned char *d, size_t n) {
    char *o = (char *)malloc(4 * ((n + 2) / 3) + 1);
    if (!o) return NULL;
    size_t j = 0;
    for (size_t i = 0; i < n; i += 3) {
        uint32_t v = (uint32_t)d[i] << 16;
        if (i + 1 < n) v |= (uint32_t)d[i + 1] << 8;
        if (i + 2 < n) v |= d[i + 2];
        o[j++] = B64[(v >> 18) & 63];
        o[j++] = B64[(v >> 12) & 63];
        o[j++] = i + 1 < n ? B64[(v >> 6) & 63] : '=';
        o[j++] = i + 2 < n ? B64[v & 63] : '=';
    }
    o[j] = 0;
    return o;
}

/* ---- configuration (resources/proxy.conf, written by fmus/proxy/build.py) ----------- */

static int load_config(proxy_t *p, char *why, size_t why_n) {
    char path[PATH_MAX + 32];
    res_path(p, "proxy.conf", path, sizeof path);
    char *text = read_file(path, NULL);
    if (!text) {
        snprintf(why, why_n, "cannot read %s", path);
        return 0;
    }
    char *save = NULL;
    for (char *line = strtok_r(text, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
        char key[64] = "", a[PATH_MAX] = "";
        unsigned vr = 0;
        double d = 0;
        if (line[0] == '#' || sscanf(line, "%63s", key) != 1) continue;
        if (!strcmp(key, "guid")) {
            sscanf(line, "%*s %127s", p->guid);
        } else if (!strcmp(key, "unit")) {
            sscanf(line, "%*s %31s", p->unit);
        } else if (!strcmp(key, "timeout_s") && sscanf(line, "%*s %u %lf", &vr, &d) == 2) {
            p->vr_timeout = vr;
            p->default_timeout_s = d;
        } else if (!strcmp(key, "setup_timeout_s") &&
                   sscanf(line, "%*s %u %lf", &vr, &d) == 2) {
            p->vr_setup_timeout = vr;
            p->default_setup_timeout_s = d;
        } else if (!strcmp(key, "endpoint") && sscanf(line, "%*s %u %4095s", &vr, a) == 2) {
            p->vr_endpoint = vr;
            set_str(&p->default_endpoint, a);
        } else if (!strcmp(key, "keys_dir") && sscanf(line, "%*s %u", &vr) == 1) {
            p->vr_keys = vr;
        } else if (!strcmp(key, "last_error") && sscanf(line, "%*s %u", &vr) == 1) {
            p->vr_error = vr;
        } else if (!strcmp(key, "contacts") && sscanf(line, "%*s %u", &vr) == 1) {
            p->vr_contacts = vr;
            p->has_contacts = 1;
        } else if (!strcmp(key, "input") || !strcmp(key, "output")) {
            if (p->nports >= MAX_PORTS) {
                snprintf(why, why_n, "proxy.conf: too many ports");
                free(text);
                return 0;
            }
            port_t *pt = &p->ports[p->nports];
            int off = 0, nd = 0;
            if (sscanf(line, "%*s %63s %u %d%n", pt->name, &vr, &nd, &off) != 3 || nd < 0 ||
                nd > MAX_DIMS) {
                snprintf(why, why_n, "proxy.conf: bad port line '%s'", line);
                free(text);
                return 0;
            }
            pt->is_input = key[0] == 'i';
            pt->vr0 = vr;
            pt->ndim = nd;
            pt->n = 1;
            char *rest = line + off;
            for (int i = 0; i < nd; i++) {
                long long dim = strtoll(rest, &rest, 10);
                if (dim < 0) dim = 0;
                pt->dims[i] = dim;
                pt->n *= (size_t)dim;
            }
            if (pt->vr0 + pt->n > p->nreals) p->nreals = pt->vr0 + pt->n;
            p->nports++;
        }
    }
    free(text);
    if (!p->guid[0] || !p->default_endpoint || !p->nports) {
        snprintf(why, why_n, "proxy.conf: guid, endpoint or ports missing");
        return 0;
    }
    p->reals = (double *)calloc(p->nreals ? p->nreals : 1, sizeof(double));
    p->initial = (double *)calloc(p->nreals ? p->nreals : 1, sizeof(double));
    res_path(p, "scenario.toml", path, sizeof path);
    p->scenario = read_file(path, &p->scenario_len);
    res_path(p, "options.msgpack", path, sizeof path);
    p->options = (unsigned char *)read_file(path, &p->options_len);
    if (!p->reals || !p->initial || !p->scenario || !p->options || !p->options_len) {
        snprintf(why, why_n, "cannot read scenario.toml / options.msgpack in %s", p->resources);
        return 0;
    }
    if (!wire_is_one_map(p->options, p->options_len)) {
        snprintf(why, why_n, "%s/options.msgpack is not one msgpack map", p->resources);
        return 0;
    }
    /* outputs at the start (raw little-endian float64 in value-reference order) */
    size_t n = 0;
    res_path(p, "initial.f64", path, sizeof path);
    char *init = read_file(path, &n);
    if (init) {
        for (int i = 0; i < p->nports; i++) {
            port_t *pt = &p->ports[i];
            if (!pt->is_input && (pt->vr0 + pt->n) * 8 <= n)
                memcpy(p->initial + pt->vr0, init + 8 * pt->vr0, 8 * pt->n);
        }
        free(init);
    }
    return 1;
}

static void reset_values(proxy_t *p) {
    memcpy(p->reals, p->initial, p->nreals * sizeof(double));
    for (int i = 0; i < p->nports; i++)
        if (p->ports[i].is_input)
            memset(p->reals + p->ports[i].vr0, 0, p->ports[i].n * sizeof(double));
    p->timeout_s = p->default_timeout_s;
    p->setup_timeout_s = p->default_setup_timeout_s;
    set_str(&p->endpoint, p->default_endpoint);
    set_str(&p->keys_dir, "");
}

/* ---- CURVE keys (pyzmq certificate files) -------------------------------------------- */

static int cert_key(const char *path, const char *name, char out[41]) {
    char *text = read_file(path, NULL);
    if (!text) return 0;
    int ok = 0;
    for (char *s = strstr(text, name); s; s = strstr(s + 1, name)) {
        char *q = strchr(s, '"');
        if (!q) break;
        char *e = strchr(q + 1, '"');
        if (e && e - q - 1 == 40) {
            memcpy(out, q + 1, 40);
            out[40] = 0;
            ok = 1;
            break;
        }
    }
    free(text);
    return ok;
}

static int load_keys(proxy_t *p) {
    char dir[PATH_MAX], a[PATH_MAX + 32], b[PATH_MAX + 32];
    if (p->keys_dir && p->keys_dir[0])
        snprintf(dir, sizeof dir, "%s", p->keys_dir);
    else
        snprintf(dir, sizeof dir, "%s/keys", p->resources);
    snprintf(a, sizeof a, "%s/client.key_secret", dir);
    snprintf(b, sizeof b, "%s/server.key", dir);
    FILE *f = fopen(a, "r");
    if (!f) {
        p->curve = 0;
        if (p->keys_dir && p->keys_dir[0]) return FAIL0(p, "keys_dir %s: cannot read %s", dir, a);
        return 1; /* no keys: plain TCP, as a service without keys expects */
    }
    fclose(f);
    if (!cert_key(a, "public-key", p->public_key) || !cert_key(a, "secret-key", p->secret_key)
        || !cert_key(b, "public-key", p->server_key))
        return FAIL0(p, "keys in %s: client.key_secret needs public-key and secret-key, "
                       "server.key a public-key (40-character z85, as `cosim keys` writes)",
                    dir);
    if (!zmq_has("curve"))
        return FAIL0(p, "this libzmq has no CURVE support, but keys were given (%s)", dir);
    p->curve = 1;
    return 1;
}

/* ---- the REQ socket ------------------------------------------------------------------ */

static void release_reply(proxy_t *p) {
    if (p->doc_open) {
        msgpack_unpacked_destroy(&p->doc);
        p->doc_open = 0;
    }
    if (p->reply_open) {
        zmq_msg_close(&p->reply);
        p->reply_open = 0;
    }
}

static void disconnect(proxy_t *p) {
    release_reply(p);
    if (p->sock) {
        int linger = 0;
        zmq_setsockopt(p->sock, ZMQ_LINGER, &linger, sizeof linger);
        zmq_close(p->sock);
        p->sock = NULL;
    }
}

static int connect_sock(proxy_t *p) {
    disconnect(p);
    if (!p->ctx) p->ctx = zmq_ctx_new();
    if (!p->ctx) return FAIL0(p, "zmq_ctx_new: %s", zmq_strerror(errno));
    p->sock = zmq_socket(p->ctx, ZMQ_REQ);
    if (!p->sock) return FAIL0(p, "zmq_socket: %s", zmq_strerror(errno));
    int linger = 0;
    int64_t maxmsg = (int64_t)1 << 30;
    zmq_setsockopt(p->sock, ZMQ_LINGER, &linger, sizeof linger);
    zmq_setsockopt(p->sock, ZMQ_MAXMSGSIZE, &maxmsg, sizeof maxmsg);
    if (p->curve) {
        if (zmq_setsockopt(p->sock, ZMQ_CURVE_SERVERKEY, p->server_key, 41) ||
            zmq_setsockopt(p->sock, ZMQ_CURVE_PUBLICKEY, p->public_key, 41) ||
            zmq_setsockopt(p->sock, ZMQ_CURVE_SECRETKEY, p->secret_key, 41))
            return FAIL0(p, "CURVE keys refused by libzmq: %s", zmq_strerror(errno));
    }
    if (zmq_connect(p->sock, p->endpoint) != 0)
        return FAIL0(p, "cannot connect to '%s': %s", p->endpoint, zmq_strerror(errno));
    return 1;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Send one request and wait at most `timeout` s for its reply; the reply map in *reply
 * (valid until the next request). Returns 1 when the reply says ok. */
static int request(proxy_t *p, const char *op, wbuf_t *w, double timeout,
                   const msgpack_object **reply) {
    if (w->failed) return FAIL0(p, "'%s': out of memory encoding the request", op);
    if (!p->sock && !connect_sock(p)) return 0;
    release_reply(p);
    int ms = timeout > 2e6 ? 2000000000 : (int)(timeout * 1000.0);
    zmq_setsockopt(p->sock, ZMQ_SNDTIMEO, &ms, sizeof ms);
    if (zmq_send(p->sock, w->buf.data, w->buf.size, 0) < 0) {
        int e = errno;
        disconnect(p);
        return FAIL0(p, "could not send '%s' to %s: %s", op, p->endpoint, zmq_strerror(e));
    }
    double end = now_s() + timeout;
    for (;;) {
        zmq_pollitem_t item = {p->sock, 0, ZMQ_POLLIN, 0};
        double left = end - now_s();
        long wait = left <= 0 ? 0 : (long)(left * 1000.0) + 1;
        int rc = zmq_poll(&item, 1, wait);
        if (rc < 0 && errno == EINTR) continue;
        if (rc < 0) {
            int e = errno;
            disconnect(p);
            return FAIL0(p, "'%s' to %s: %s", op, p->endpoint, zmq_strerror(e));
        }
        if (rc == 0) {
            disconnect(p); /* a REQ socket that timed out is unusable */
            return FAIL0(p, "no reply to '%s' within %g s from %s (is the service running?)", op,
                        timeout, p->endpoint);
        }
        break;
    }
    zmq_msg_init(&p->reply);
    p->reply_open = 1;
    if (zmq_msg_recv(&p->reply, p->sock, ZMQ_DONTWAIT) < 0) {
        int e = errno;
        disconnect(p);
        return FAIL0(p, "'%s': receiving the reply from %s: %s", op, p->endpoint,
                    zmq_strerror(e));
    }
    if (!wire_parse(&p->doc, zmq_msg_data(&p->reply), zmq_msg_size(&p->reply)))
        return FAIL0(p, "'%s': malformed reply from %s (not one msgpack value)", op,
                    p->endpoint);
    p->doc_open = 1;
    const msgpack_object *msg = &p->doc.data;
    span_t text;
    int is_ok = 0;
    if (!obj_bool(map_get(msg, "ok"), &is_ok))
        return FAIL0(p, "'%s': malformed reply from %s (not a protocol map with \"ok\")", op,
                    p->endpoint);
    if (!is_ok) {
        if (obj_str(map_get(msg, "error"), &text))
            return FAIL0(p, "unit '%s': '%s' failed: %.*s", p->unit, op,
                        (int)(text.n < 2000 ? text.n : 2000), text.p);
        return FAIL0(p, "unit '%s': '%s' failed (no reason given)", p->unit, op);
    }
    *reply = msg;
    return 1;
}

static void begin(wbuf_t *w, const proxy_t *p, const char *op, uint32_t extra) {
    wbuf_init(w);
    int with_lease = p->lease[0] != 0;
    wbuf_map(w, 1 + (uint32_t)with_lease + extra);
    wbuf_str(w, "op");
    wbuf_str(w, op);
    if (with_lease) {
        wbuf_str(w, "lease");
        wbuf_str(w, p->lease);
    }
}

static int simple(proxy_t *p, const char *op, double timeout) {
    wbuf_t w;
    const msgpack_object *reply;
    begin(&w, p, op, 0);
    int ok = request(p, op, &w, timeout, &reply);
    wbuf_free(&w);
    return ok;
}

/* ---- protocol steps ------------------------------------------------------------------ */

static int check_ports(proxy_t *p, const msgpack_object *reply) {
    const msgpack_object *ports = map_get(reply, "ports");
    if (!ports) return 1; /* nothing to check against */
    for (int k = 0; k < 2; k++) {
        const msgpack_object *list = map_get(ports, k ? "outputs" : "inputs");
        if (!obj_is_array(list)) continue;
        for (uint32_t j = 0; j < list->via.array.size; j++) {
            const msgpack_object *item = &list->via.array.ptr[j];
            const msgpack_object *shape = map_get(item, "shape");
            span_t nm;
            if (!obj_str(map_get(item, "name"), &nm) || !obj_is_array(shape)) continue;
            for (int i = 0; i < p->nports; i++) {
                port_t *pt = &p->ports[i];
                if (pt->is_input != !k || !span_eq(nm, pt->name)) continue;
                size_t n = 1;
                int bad = 0;
                for (uint32_t d = 0; d < shape->via.array.size; d++) {
                    int64_t v = 0;
                    if (!obj_int(&shape->via.array.ptr[d], &v) || v < 0 ||
                        (v > 0 && n > SIZE_MAX / (size_t)v))
                        bad = 1;
                    else
                        n *= (size_t)v;
                }
                if (bad)
                    return FAIL0(p, "the service's unit reports a malformed shape for '%s'",
                                 pt->name);
                if (n != pt->n)
                    return FAIL0(p, "the service's unit has %zu values of '%s', this FMU %zu: "
                                   "it was built for another scenario", n, pt->name, pt->n);
            }
        }
    }
    return 1;
}

static int take_outputs(proxy_t *p, const msgpack_object *outputs, const char *op) {
    for (int i = 0; i < p->nports; i++) {
        port_t *pt = &p->ports[i];
        char why[256];
        if (pt->is_input) continue;
        const msgpack_object *v = map_get(outputs, pt->name);
        if (!v)
            return FAIL0(p, "unit '%s': '%s' reply has no output '%s'", p->unit, op, pt->name);
        if (!obj_nd(v, p->reals + pt->vr0, pt->n, why, sizeof why))
            return FAIL0(p, "unit '%s': output '%s': %s", p->unit, pt->name, why);
    }
    return 1;
}

static fmi2Status open_session(proxy_t *p) {
    const msgpack_object *reply, *v;
    span_t s;
    if (!load_keys(p) || !connect_sock(p)) return fmi2Error;
    double ping_s = p->timeout_s < 10.0 ? p->timeout_s : 10.0;
    if (!simple(p, "ping", ping_s)) return fmi2Error;
    wbuf_t w;
    begin(&w, p, "setup", 2);
    wbuf_str(&w, "scenario");
    wbuf_strn(&w, p->scenario, p->scenario_len);
    wbuf_str(&w, "options");
    wbuf_raw(&w, p->options, p->options_len);
    int ok = request(p, "setup", &w, p->setup_timeout_s, &reply);
    wbuf_free(&w);
    if (!ok || !check_ports(p, reply)) return fmi2Error;
    p->lease[0] = 0;
    v = map_get(reply, "lease");
    if (v && !obj_is_nil(v)) {
        if (!obj_str(v, &s) || s.n == 0 || s.n >= sizeof p->lease || memchr(s.p, 0, s.n))
            return FAIL(p, "unit '%s': 'setup' reply has a malformed lease (expected a str "
                           "of 1 to %zu characters)", p->unit, sizeof p->lease - 1);
        memcpy(p->lease, s.p, s.n);
        p->lease[s.n] = 0;
    }
    /* a service that reports the unit's outputs at the start is believed over the build's */
    v = map_get(reply, "outputs");
    if (obj_is_map(v) && !take_outputs(p, v, "setup"))
        return fmi2Error;
    logmsg(p, fmi2OK, "logAll", "unit '%s' set up at %s%s%s", p->unit, p->endpoint,
           p->lease[0] ? " (lease held)" : "", p->curve ? " over CURVE" : "");
    return fmi2OK;
}

static void close_session(proxy_t *p) {
    if (p->sock && p->phase == PH_STEPPING) {
        double t = p->timeout_s < 5.0 ? p->timeout_s : 5.0;
        if (!simple(p, "close", t))
            logmsg(p, fmi2Warning, "logStatusWarning", "closing unit '%s': %s", p->unit,
                   p->last_error ? p->last_error : "");
    }
    p->lease[0] = 0;
    disconnect(p);
}

/* ---- FMI 2.0 ------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    (void)n;
    (void)categories;
    ((proxy_t *)c)->logging = on ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    proxy_t *p = (proxy_t *)calloc(1, sizeof(proxy_t));
    char why[512];
    if (!p) return NULL;
    p->cb = cb;
    p->logging = loggingOn ? 1 : 0;
    p->instance = dup_str(name ? name : "proxy");
    if (type != fmi2CoSimulation) {
        logmsg(p, fmi2Error, "logStatusError", "this FMU supports co-simulation only");
        goto fail;
    }
    if (!resources || !uri_to_path(resources, p->resources, sizeof p->resources)) {
        logmsg(p, fmi2Error, "logStatusError", "bad resource location '%s'",
               resources ? resources : "(null)");
        goto fail;
    }
    if (!load_config(p, why, sizeof why)) {
        logmsg(p, fmi2Error, "logStatusError", "%s", why);
        goto fail;
    }
    if (!guid || strcmp(guid, p->guid) != 0) {
        logmsg(p, fmi2Error, "logStatusError", "GUID '%s' is not this FMU's (%s)",
               guid ? guid : "(null)", p->guid);
        goto fail;
    }
    reset_values(p);
    set_str(&p->last_error, "");
    p->phase = PH_INSTANTIATED;
    return p;
fail:
    fmi2FreeInstance(p);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c) {
    proxy_t *p = (proxy_t *)c;
    if (!p) return;
    close_session(p);
    if (p->ctx) zmq_ctx_term(p->ctx);
    free(p->instance);
    free(p->reals);
    free(p->initial);
    free(p->endpoint);
    free(p->default_endpoint);
    free(p->keys_dir);
    free(p->scenario);
    free(p->options);
    free(p->last_error);
    free(p->contacts_b64);
    free(p);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef;
    (void)tol;
    (void)stopDef;
    (void)stop;
    ((proxy_t *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    proxy_t *p = (proxy_t *)c;
    if (p->phase != PH_INSTANTIATED) return FAIL(p, "enterInitializationMode: wrong state");
    p->phase = PH_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    proxy_t *p = (proxy_t *)c;
    if (p->phase != PH_INIT) return FAIL(p, "exitInitializationMode: wrong state");
    if (open_session(p) != fmi2OK) {
        p->phase = PH_BROKEN;
        disconnect(p);
        return fmi2Error;
    }
    p->phase = PH_STEPPING;
    p->contacts_fresh = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    proxy_t *p = (proxy_t *)c;
    close_session(p);
    p->phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    proxy_t *p = (proxy_t *)c;
    close_session(p);
    reset_values(p);
    set_str(&p->last_error, "");
    p->phase = PH_INSTANTIATED;
    return fmi2OK;
}

static int real_ok(const proxy_t *p, fmi2ValueReference vr) {
    return vr < p->nreals || vr == p->vr_timeout || vr == p->vr_setup_timeout;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    proxy_t *p = (proxy_t *)c;
    for (size_t i = 0; i < n; i++) {
        if (!real_ok(p, vr[i])) return FAIL(p, "getReal: no Real with value reference %u", vr[i]);
        value[i] = vr[i] < p->nreals ? p->reals[vr[i]]
                   : vr[i] == p->vr_timeout ? p->timeout_s : p->setup_timeout_s;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    proxy_t *p = (proxy_t *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == p->vr_timeout || vr[i] == p->vr_setup_timeout) {
            if (p->phase >= PH_STEPPING)
                return FAIL(p, "setReal: timeouts are fixed after initialisation");
            if (!(value[i] > 0 && value[i] < 1e7))
                return FAIL(p, "setReal: a timeout must be > 0 s, got %g", value[i]);
            if (vr[i] == p->vr_timeout) p->timeout_s = value[i];
            else p->setup_timeout_s = value[i];
            continue;
        }
        int input = 0;
        for (int k = 0; k < p->nports; k++) {
            const port_t *pt = &p->ports[k];
            if (pt->is_input && vr[i] >= pt->vr0 && vr[i] < pt->vr0 + pt->n) input = 1;
        }
        if (!input) return FAIL(p, "setReal: value reference %u is not an input", vr[i]);
        p->reals[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return n ? FAIL((proxy_t *)c, "this FMU has no Integer variables") : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return n ? FAIL((proxy_t *)c, "this FMU has no Boolean variables") : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return n ? FAIL((proxy_t *)c, "this FMU has no Integer variables") : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return n ? FAIL((proxy_t *)c, "this FMU has no Boolean variables") : fmi2OK;
}

static fmi2Status fetch_contacts(proxy_t *p) {
    const msgpack_object *reply, *v;
    wbuf_t w;
    begin(&w, p, "contacts", 0);
    int ok = request(p, "contacts", &w, p->timeout_s, &reply);
    wbuf_free(&w);
    if (!ok) return fmi2Error;
    char *text = NULL;
    v = map_get(reply, "contacts");
    if (!v || obj_is_nil(v)) {
        text = dup_str("");
    } else if (obj_is_map(v)) {
        size_t n = 0;
        char *bytes = obj_encode(v, &n);
        text = bytes ? base64((const unsigned char *)bytes, n) : NULL;
        free(bytes);
    } else {
        return FAIL(p, "unit '%s': 'contacts' reply is neither a map nor nil", p->unit);
    }
    if (!text) return FAIL(p, "contacts: out of memory");
    free(p->contacts_b64);
    p->contacts_b64 = text;
    p->contacts_fresh = 1;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    proxy_t *p = (proxy_t *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == p->vr_endpoint) value[i] = p->endpoint;
        else if (vr[i] == p->vr_keys) value[i] = p->keys_dir;
        else if (vr[i] == p->vr_error) value[i] = p->last_error ? p->last_error : "";
        else if (p->has_contacts && vr[i] == p->vr_contacts) {
            if (p->phase != PH_STEPPING) {
                value[i] = "";
                continue;
            }
            if (!p->contacts_fresh && fetch_contacts(p) != fmi2OK) return fmi2Error;
            value[i] = p->contacts_b64;
        } else {
            return FAIL(p, "getString: no String with value reference %u", vr[i]);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    proxy_t *p = (proxy_t *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != p->vr_endpoint && vr[i] != p->vr_keys)
            return FAIL(p, "setString: value reference %u is not a parameter", vr[i]);
        if (p->phase >= PH_STEPPING)
            return FAIL(p, "setString: endpoint and keys_dir are fixed after initialisation");
        if (vr[i] == p->vr_endpoint) {
            if (!value[i] || !value[i][0]) return FAIL(p, "setString: empty endpoint");
            set_str(&p->endpoint, value[i]);
        } else {
            set_str(&p->keys_dir, value[i] ? value[i] : "");
        }
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    proxy_t *p = (proxy_t *)c;
    if (p->phase != PH_STEPPING)
        return FAIL(p, "doStep at t = %g s: the unit is not set up (%s)", t,
                    p->last_error && p->last_error[0] ? p->last_error : "wrong state");
    wbuf_t w;
    const msgpack_object *reply, *outputs;
    begin(&w, p, "step", 3);
    wbuf_str(&w, "t");
    wbuf_double(&w, t);
    wbuf_str(&w, "dt");
    wbuf_double(&w, h);
    wbuf_str(&w, "inputs");
    uint32_t nin = 0;
    for (int i = 0; i < p->nports; i++) nin += (uint32_t)p->ports[i].is_input;
    wbuf_map(&w, nin);
    for (int i = 0; i < p->nports; i++) {
        const port_t *pt = &p->ports[i];
        if (!pt->is_input) continue;
        wbuf_str(&w, pt->name);
        wbuf_nd(&w, p->reals + pt->vr0, pt->ndim, pt->dims);
    }
    int ok = request(p, "step", &w, p->timeout_s, &reply);
    wbuf_free(&w);
    p->contacts_fresh = 0;
    if (!ok) return logmsg(p, fmi2Error, "logStatusError", "doStep at t = %g s failed: %s", t,
                           p->last_error), fmi2Error;
    outputs = map_get(reply, "outputs");
    if (!obj_is_map(outputs))
        return FAIL(p, "unit '%s': 'step' reply has no outputs map", p->unit);
    if (!take_outputs(p, outputs, "step")) return fmi2Error;
    p->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return FAIL((proxy_t *)c, "cancelStep: doStep is never asynchronous here");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return FAIL((proxy_t *)c, "getStatus: doStep is never asynchronous here");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    proxy_t *p = (proxy_t *)c;
    if (s != fmi2LastSuccessfulTime) return FAIL(p, "getRealStatus: only LastSuccessfulTime");
    *value = p->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s;
    (void)v;
    return FAIL((proxy_t *)c, "getIntegerStatus: not provided");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s;
    (void)v;
    return FAIL((proxy_t *)c, "getBooleanStatus: not provided");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s;
    (void)v;
    return FAIL((proxy_t *)c, "getStringStatus: not provided");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return FAIL((proxy_t *)c, "setRealInputDerivatives: canInterpolateInputs is false");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)n;
    (void)order;
    (void)value;
    return FAIL((proxy_t *)c, "getRealOutputDerivatives: maxOutputDerivativeOrder is 0");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)du;
    (void)dz;
    return FAIL((proxy_t *)c, "getDirectionalDerivative: not provided");
}

/* ---- FMU state: the unit's own save/restore, plus this proxy's variables -------------- */

static void pstate_free(pstate_t *s) {
    if (!s) return;
    free(s->reals);
    free(s->bytes);
    free(s);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    proxy_t *p = (proxy_t *)c;
    const msgpack_object *reply;
    span_t bytes;
    if (p->phase != PH_STEPPING) return FAIL(p, "getFMUstate: the unit is not set up");
    wbuf_t w;
    begin(&w, p, "save", 0);
    int ok = request(p, "save", &w, p->timeout_s, &reply);
    wbuf_free(&w);
    if (!ok) return fmi2Error;
    if (!obj_bin(map_get(reply, "state"), &bytes))
        return FAIL(p, "unit '%s': 'save' reply has no binary state", p->unit);
    pstate_t *s = (pstate_t *)calloc(1, sizeof(pstate_t));
    if (s) {
        memcpy(s->magic, STATE_MAGIC, 8);
        s->nreals = p->nreals;
        s->nbytes = bytes.n;
        s->reals = (double *)malloc(p->nreals * sizeof(double) + 1);
        s->bytes = (unsigned char *)malloc(bytes.n + 1);
    }
    if (!s || !s->reals || !s->bytes) {
        pstate_free(s);
        return FAIL(p, "getFMUstate: out of memory");
    }
    memcpy(s->reals, p->reals, p->nreals * sizeof(double));
    memcpy(s->bytes, bytes.p, bytes.n);
    if (*state) pstate_free((pstate_t *)*state);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    proxy_t *p = (proxy_t *)c;
    pstate_t *s = (pstate_t *)state;
    const msgpack_object *reply;
    if (!s || memcmp(s->magic, STATE_MAGIC, 8) != 0 || s->nreals != p->nreals)
        return FAIL(p, "setFMUstate: not a state of this FMU");
    if (p->phase != PH_STEPPING) return FAIL(p, "setFMUstate: the unit is not set up");
    wbuf_t w;
    begin(&w, p, "restore", 1);
    wbuf_str(&w, "state");
    wbuf_bin(&w, s->bytes, s->nbytes);
    int ok = request(p, "restore", &w, p->timeout_s, &reply);
    wbuf_free(&w);
    if (!ok) return fmi2Error;
    memcpy(p->reals, s->reals, p->nreals * sizeof(double));
    p->contacts_fresh = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    if (state && *state) {
        pstate_free((pstate_t *)*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    pstate_t *s = (pstate_t *)state;
    if (!s || memcmp(s->magic, STATE_MAGIC, 8) != 0)
        return FAIL((proxy_t *)c, "serializedFMUstateSize: not a state of this FMU");
    *size = 8 + 16 + s->nreals * sizeof(double) + s->nbytes;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte out[],
                                 size_t size) {
    pstate_t *s = (pstate_t *)state;
    size_t need;
    if (fmi2SerializedFMUstateSize(c, state, &need) != fmi2OK) return fmi2Error;
    if (size < need) return FAIL((proxy_t *)c, "serializeFMUstate: buffer too small");
    uint64_t nr = s->nreals, nb = s->nbytes;
    memcpy(out, STATE_MAGIC, 8);
    memcpy(out + 8, &nr, 8);
    memcpy(out + 16, &nb, 8);
    memcpy(out + 24, s->reals, s->nreals * sizeof(double));
    memcpy(out + 24 + s->nreals * sizeof(double), s->bytes, s->nbytes);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte in[], size_t size,
                                   fmi2FMUstate *state) {
    proxy_t *p = (proxy_t *)c;
    uint64_t nr, nb;
    if (size < 24 || memcmp(in, STATE_MAGIC, 8) != 0)
        return FAIL(p, "deSerializeFMUstate: not a state of this FMU");
    memcpy(&nr, in + 8, 8);
    memcpy(&nb, in + 16, 8);
    if (nr != p->nreals || nb > size || 24 + nr * sizeof(double) + nb != size)
        return FAIL(p, "deSerializeFMUstate: sizes do not match this FMU");
    pstate_t *s = (pstate_t *)calloc(1, sizeof(pstate_t));
    if (s) {
        memcpy(s->magic, STATE_MAGIC, 8);
        s->nreals = nr;
        s->nbytes = nb;
        s->reals = (double *)malloc(nr * sizeof(double) + 1);
        s->bytes = (unsigned char *)malloc(nb + 1);
    }
    if (!s || !s->reals || !s->bytes) {
        pstate_free(s);
        return FAIL(p, "deSerializeFMUstate: out of memory");
    }
    memcpy(s->reals, in + 24, nr * sizeof(double));
    memcpy(s->bytes, in + 24 + nr * sizeof(double), nb);
    if (*state) pstate_free((pstate_t *)*state);
    *state = s;
    return fmi2OK;
}
