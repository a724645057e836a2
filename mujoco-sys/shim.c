/*
 * The C error trap of smal's MuJoCo binding.
 *
 * mju_error must never return into the engine, and in 2.2.2 its default path waits on stdin and
 * calls exit(1). Every engine entry smal uses goes through one guarded function here: it installs
 * MuJoCo's thread-local error hook, calls setjmp, runs the engine call, and clears the hook. The
 * hook copies the message into a thread-local buffer and longjmps back, so the entry returns 1 and
 * the caller (Rust) turns it into an error. No Rust frame ever sits between setjmp and longjmp.
 */
#include "shim.h"

#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* private hooks exported by libmujoco 2.2.2 but absent from its header */
extern void _mjPRIVATE__set_tls_error_fn(void (*h)(const char*));
extern void (*_mjPRIVATE__get_tls_error_fn(void))(const char*);
extern void _mjPRIVATE__set_tls_warning_fn(void (*h)(const char*));
extern void (*_mjPRIVATE__get_tls_warning_fn(void))(const char*);

static _Thread_local jmp_buf* smal_jmp = NULL;
static _Thread_local char smal_errbuf[SMAL_ERRBUF_SIZE];
static _Thread_local char smal_warnbuf[SMAL_ERRBUF_SIZE];
static _Thread_local int smal_warncount = 0;
static _Thread_local char smal_loadlog[SMAL_LOADLOG_SIZE];
static _Thread_local size_t smal_loadlog_len = 0;

static void copy_msg(char* dst, const char* msg) {
  if (!msg) msg = "(no message)";
  size_t n = strlen(msg);
  if (n > SMAL_ERRBUF_SIZE - 1) n = SMAL_ERRBUF_SIZE - 1;
  memmove(dst, msg, n);
  dst[n] = 0;
}

/* thread-local error hook: record and jump back to the guarded entry */
static void smal_tls_error(const char* msg) {
  copy_msg(smal_errbuf, msg);
  if (smal_jmp) {
    longjmp(*smal_jmp, 1);
  }
  /* unreachable while a guard is set; never return into the engine */
  fprintf(stderr, "smal: unguarded MuJoCo error: %s\n", smal_errbuf);
  abort();
}

/* warning hook: count and keep the last message; never prints, never writes MUJOCO_LOG.TXT */
static void smal_warning(const char* msg) {
  copy_msg(smal_warnbuf, msg);
  smal_warncount++;
}

/* warning hook while a model loads: append the message and a newline to the load log; a message
 * that no longer fits is dropped (the log stays NUL-terminated) */
static void smal_collect_warning(const char* msg) {
  if (!msg) msg = "(no message)";
  size_t n = strlen(msg);
  if (smal_loadlog_len + n + 2 > SMAL_LOADLOG_SIZE) return;
  memcpy(smal_loadlog + smal_loadlog_len, msg, n);
  smal_loadlog_len += n;
  smal_loadlog[smal_loadlog_len++] = '\n';
  smal_loadlog[smal_loadlog_len] = 0;
}

/* last-resort global error handler: reached only outside every guard */
static void smal_global_error(const char* msg) {
  fprintf(stderr, "smal: fatal MuJoCo error outside a guarded call: %s\n", msg ? msg : "");
  abort();
}

void smal_install_global_handlers(void) {
  mju_user_error = smal_global_error;
  mju_user_warning = smal_warning;
}

const char* smal_last_error(void) { return smal_errbuf; }
const char* smal_last_warning(void) { return smal_warnbuf; }

int smal_take_warning_count(void) {
  int n = smal_warncount;
  smal_warncount = 0;
  return n;
}

/*
 * mj_loadXML with the parser's warnings collected. mj_loadXML traps its own errors (the compiler
 * installs and restores its handlers), so no error hook is set here: a longjmp across its C++
 * frames would leave its mutex locked. Only the thread-local warning hook is set, so warnings the
 * XML parser raises before compilation ("XML contains a 'NaN'") land in the load log instead of
 * the counting global handler; the compiler's own warnings still come back in `error`.
 */
mjModel* smal_load_xml(const char* filename, const mjVFS* vfs, char* error, int error_sz) {
  void (*prev)(const char*) = _mjPRIVATE__get_tls_warning_fn();
  smal_loadlog_len = 0;
  smal_loadlog[0] = 0;
  _mjPRIVATE__set_tls_warning_fn(smal_collect_warning);
  mjModel* m = mj_loadXML(filename, vfs, error, error_sz);
  _mjPRIVATE__set_tls_warning_fn(prev);
  return m;
}

const char* smal_load_warnings(void) { return smal_loadlog; }

/* run BODY with the error trap set; evaluates to 0, or 1 after a trapped mju_error */
#define SMAL_GUARDED(BODY)                         \
  do {                                             \
    jmp_buf env;                                   \
    jmp_buf* volatile prev = smal_jmp;             \
    smal_errbuf[0] = 0;                            \
    _mjPRIVATE__set_tls_error_fn(smal_tls_error);  \
    _mjPRIVATE__set_tls_warning_fn(smal_warning);  \
    if (setjmp(env) == 0) {                        \
      smal_jmp = &env;                             \
      BODY;                                        \
      smal_jmp = prev;                             \
      _mjPRIVATE__set_tls_error_fn(NULL);          \
      _mjPRIVATE__set_tls_warning_fn(NULL);        \
      return 0;                                    \
    }                                              \
    smal_jmp = prev;                               \
    _mjPRIVATE__set_tls_error_fn(NULL);            \
    _mjPRIVATE__set_tls_warning_fn(NULL);          \
    return 1;                                      \
  } while (0)

int smal_step(const mjModel* m, mjData* d, int nstep) {
  SMAL_GUARDED(for (int i = 0; i < nstep; i++) mj_step(m, d));
}

int smal_step_with_ctrl(const mjModel* m, mjData* d, const mjtNum* ctrl, int nstep) {
  SMAL_GUARDED({
    mju_copy(d->ctrl, ctrl, m->nu);
    for (int i = 0; i < nstep; i++) mj_step(m, d);
  });
}

int smal_forward(const mjModel* m, mjData* d) { SMAL_GUARDED(mj_forward(m, d)); }

int smal_reset_data(const mjModel* m, mjData* d) { SMAL_GUARDED(mj_resetData(m, d)); }

int smal_reset_data_keyframe(const mjModel* m, mjData* d, int key) {
  SMAL_GUARDED(mj_resetDataKeyframe(m, d, key));
}

int smal_make_data(const mjModel* m, mjData** out) { SMAL_GUARDED(*out = mj_makeData(m)); }

int smal_copy_data(mjData* dest, const mjModel* m, const mjData* src, mjData** out) {
  SMAL_GUARDED(*out = mj_copyData(dest, m, src));
}

int smal_copy_model(mjModel* dest, const mjModel* m, mjModel** out) {
  SMAL_GUARDED(*out = mj_copyModel(dest, m));
}

int smal_rne_post_constraint(const mjModel* m, mjData* d) {
  SMAL_GUARDED(mj_rnePostConstraint(m, d));
}

int smal_ray(const mjModel* m, const mjData* d, const mjtNum* pnt, const mjtNum* vec,
             const mjtByte* geomgroup, mjtByte flg_static, int bodyexclude, int* geomid,
             mjtNum* dist) {
  SMAL_GUARDED(*dist = mj_ray(m, d, pnt, vec, geomgroup, flg_static, bodyexclude, geomid));
}

/*
 * Offscreen rendering through OSMesa (Mesa's software rasteriser), loaded at run time.
 *
 * libmujoco 2.2.2 links no GL library: mjr_makeContext loads the GL functions through whatever
 * platform library is already in the process. Its loader first looks for eglGetProcAddress,
 * OSMesaGetProcAddress and glXGetProcAddressARB in the global symbol table (dlopen(NULL)), then
 * walks the loaded libraries for libGLX/libGL/libEGL/libOSMesa. Loading libOSMesa here with
 * RTLD_GLOBAL makes the first lookup find OSMesaGetProcAddress, so no X server, EGL device or GPU
 * is needed, and a binary that never renders never needs libOSMesa at all.
 */
#include <dlfcn.h>
#include <pthread.h>

typedef void* smal_osmesa_ctx;
typedef smal_osmesa_ctx (*smal_osmesa_create_fn)(unsigned int format, int depth, int stencil,
                                                 int accum, smal_osmesa_ctx share);
typedef unsigned char (*smal_osmesa_current_fn)(smal_osmesa_ctx ctx, void* buffer,
                                                unsigned int type, int width, int height);
typedef void (*smal_osmesa_destroy_fn)(smal_osmesa_ctx ctx);

/* values from GL/osmesa.h and GL/gl.h, so the build needs no GL headers */
#define SMAL_OSMESA_RGBA 0x1908
#define SMAL_GL_UNSIGNED_BYTE 0x1401

static pthread_once_t smal_osmesa_once = PTHREAD_ONCE_INIT;
static smal_osmesa_create_fn smal_osmesa_create = NULL;
static smal_osmesa_current_fn smal_osmesa_current = NULL;
static smal_osmesa_destroy_fn smal_osmesa_destroy = NULL;
static char smal_osmesa_error[SMAL_ERRBUF_SIZE];

static void smal_osmesa_load(void) {
  static const char* names[] = {"libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"};
  void* lib = NULL;
  const char* why = "not found";
  for (size_t i = 0; i < sizeof(names) / sizeof(names[0]) && !lib; i++) {
    lib = dlopen(names[i], RTLD_NOW | RTLD_GLOBAL);
    if (!lib) why = dlerror();
  }
  if (!lib) {
    snprintf(smal_osmesa_error, sizeof(smal_osmesa_error),
             "cannot load libOSMesa.so.8 (%s): install the Debian package libosmesa6 "
             "(apt-get install libosmesa6)",
             why ? why : "not found");
    return;
  }
  smal_osmesa_create = (smal_osmesa_create_fn)dlsym(lib, "OSMesaCreateContextExt");
  smal_osmesa_current = (smal_osmesa_current_fn)dlsym(lib, "OSMesaMakeCurrent");
  smal_osmesa_destroy = (smal_osmesa_destroy_fn)dlsym(lib, "OSMesaDestroyContext");
  if (!smal_osmesa_create || !smal_osmesa_current || !smal_osmesa_destroy ||
      !dlsym(lib, "OSMesaGetProcAddress")) {
    snprintf(smal_osmesa_error, sizeof(smal_osmesa_error),
             "libOSMesa lacks OSMesaCreateContextExt, OSMesaMakeCurrent, OSMesaDestroyContext or "
             "OSMesaGetProcAddress: install Debian's libosmesa6");
    smal_osmesa_create = NULL;
  }
}

struct smal_render {
  smal_osmesa_ctx ctx;
  unsigned char* buffer; /* the context's RGBA colour buffer, width x height x 4 */
  int width, height;
  int have_scene, have_con;
  mjvScene scn;
  mjvOption opt;
  mjrContext con;
};

static int smal_render_init(smal_render* r, const mjModel* m) {
  SMAL_GUARDED({
    mjv_defaultScene(&r->scn);
    mjv_makeScene(m, &r->scn, 2000);
    r->have_scene = 1;
    mjv_defaultOption(&r->opt);
    mjr_defaultContext(&r->con);
    mjr_makeContext(m, &r->con, mjFONTSCALE_100);
    r->have_con = 1;
    mjr_setBuffer(mjFB_OFFSCREEN, &r->con);
    if (r->con.currentBuffer != mjFB_OFFSCREEN) {
      mju_error("the OSMesa context has no offscreen framebuffer (framebuffer objects missing)");
    }
  });
}

void smal_render_free(smal_render* r) {
  if (!r) return;
  if (r->ctx && smal_osmesa_current) {
    smal_osmesa_current(r->ctx, r->buffer, SMAL_GL_UNSIGNED_BYTE, r->width, r->height);
  }
  if (r->have_con) mjr_freeContext(&r->con);
  if (r->have_scene) mjv_freeScene(&r->scn);
  if (r->ctx && smal_osmesa_destroy) smal_osmesa_destroy(r->ctx);
  free(r->buffer);
  free(r);
}

int smal_render_new(const mjModel* m, int width, int height, smal_render** out) {
  *out = NULL;
  smal_errbuf[0] = 0;
  pthread_once(&smal_osmesa_once, smal_osmesa_load);
  if (!smal_osmesa_create) {
    copy_msg(smal_errbuf, smal_osmesa_error);
    return 1;
  }
  if (width <= 0 || height <= 0 || width > m->vis.global.offwidth ||
      height > m->vis.global.offheight) {
    snprintf(smal_errbuf, SMAL_ERRBUF_SIZE,
             "frame size %dx%d must be positive and within the model's offscreen buffer %dx%d",
             width, height, m->vis.global.offwidth, m->vis.global.offheight);
    return 1;
  }
  smal_render* r = (smal_render*)calloc(1, sizeof(smal_render));
  if (!r) {
    copy_msg(smal_errbuf, "out of memory for the renderer");
    return 1;
  }
  r->width = width;
  r->height = height;
  r->buffer = (unsigned char*)calloc((size_t)width * (size_t)height, 4);
  r->ctx = smal_osmesa_create(SMAL_OSMESA_RGBA, 24, 8, 0, NULL);
  if (!r->buffer || !r->ctx ||
      !smal_osmesa_current(r->ctx, r->buffer, SMAL_GL_UNSIGNED_BYTE, width, height)) {
    smal_render_free(r);
    copy_msg(smal_errbuf, "OSMesa could not create or bind a GL context");
    return 1;
  }
  if (smal_render_init(r, m) != 0) {
    char msg[SMAL_ERRBUF_SIZE];
    copy_msg(msg, smal_errbuf);
    smal_render_free(r);
    copy_msg(smal_errbuf, msg);
    return 1;
  }
  *out = r;
  return 0;
}

int smal_render_frame(smal_render* r, const mjModel* m, mjData* d, const mjvCamera* cam,
                      const double* lines, int nlines, unsigned char* rgb) {
  if (!smal_osmesa_current(r->ctx, r->buffer, SMAL_GL_UNSIGNED_BYTE, r->width, r->height)) {
    copy_msg(smal_errbuf, "OSMesa could not make the renderer's context current");
    return 1;
  }
  SMAL_GUARDED({
    mjrRect viewport;
    viewport.left = 0;
    viewport.bottom = 0;
    viewport.width = r->width;
    viewport.height = r->height;
    mjvCamera c = *cam;
    mjv_updateScene(m, d, &r->opt, NULL, &c, mjCAT_ALL, &r->scn);
    /* extra capsules: from (3), to (3), width, rgba (4) each */
    for (int i = 0; i < nlines && r->scn.ngeom < r->scn.maxgeom; i++) {
      const double* l = lines + 11 * i;
      mjvGeom* g = r->scn.geoms + r->scn.ngeom;
      float rgba[4];
      rgba[0] = (float)l[7];
      rgba[1] = (float)l[8];
      rgba[2] = (float)l[9];
      rgba[3] = (float)l[10];
      mjv_initGeom(g, mjGEOM_CAPSULE, NULL, NULL, NULL, rgba);
      mjv_makeConnector(g, mjGEOM_CAPSULE, l[6], l[0], l[1], l[2], l[3], l[4], l[5]);
      g->category = mjCAT_DECOR;
      r->scn.ngeom++;
    }
    mjr_setBuffer(mjFB_OFFSCREEN, &r->con);
    mjr_render(viewport, &r->scn, &r->con);
    mjr_readPixels(rgb, NULL, viewport, &r->con);
  });
}
