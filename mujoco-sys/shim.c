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
  strncpy(dst, msg, SMAL_ERRBUF_SIZE - 1);
  dst[SMAL_ERRBUF_SIZE - 1] = 0;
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
