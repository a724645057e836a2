/* The C error trap of smal's MuJoCo binding: declarations. */
#ifndef SMAL_MUJOCO_SHIM_H
#define SMAL_MUJOCO_SHIM_H

#include <mujoco/mujoco.h>

/* Size of the thread-local buffer that holds the last trapped error message. */
#define SMAL_ERRBUF_SIZE 1024

/* Size of the thread-local log of the warnings raised while a model loads. */
#define SMAL_LOADLOG_SIZE 4096

/* Install the process-wide last-resort handlers (idempotent). */
void smal_install_global_handlers(void);

/* The last trapped error message of this thread ("" if none). */
const char* smal_last_error(void);

/* Warnings raised by MuJoCo on this thread since the last call; the counter is reset. */
int smal_take_warning_count(void);

/* The last warning message raised on this thread ("" if none). */
const char* smal_last_warning(void);

/* mj_loadXML, collecting the warnings MuJoCo raises meanwhile (see smal_load_warnings). Errors
 * come back in `error` as from mj_loadXML, which traps its own. */
mjModel* smal_load_xml(const char* filename, const mjVFS* vfs, char* error, int error_sz);

/* The warnings of this thread's last smal_load_xml, one per line ("" if none). */
const char* smal_load_warnings(void);

/* Guarded engine entries: return 0 on success, 1 if mju_error fired (message in smal_last_error). */
int smal_step(const mjModel* m, mjData* d, int nstep);
int smal_forward(const mjModel* m, mjData* d);
int smal_reset_data(const mjModel* m, mjData* d);
int smal_reset_data_keyframe(const mjModel* m, mjData* d, int key);
int smal_make_data(const mjModel* m, mjData** out);
int smal_copy_data(mjData* dest, const mjModel* m, const mjData* src, mjData** out);
int smal_copy_model(mjModel* dest, const mjModel* m, mjModel** out);
int smal_rne_post_constraint(const mjModel* m, mjData* d);
int smal_step_with_ctrl(const mjModel* m, mjData* d, const mjtNum* ctrl, int nstep);
int smal_ray(const mjModel* m, const mjData* d, const mjtNum* pnt, const mjtNum* vec,
             const mjtByte* geomgroup, mjtByte flg_static, int bodyexclude, int* geomid,
             mjtNum* dist);

/* An offscreen renderer: an OSMesa context (libOSMesa loaded at run time), a scene and a
 * MuJoCo render context. Use it on the thread that made it. */
typedef struct smal_render smal_render;

/* Creates a renderer of width x height pixels (within m->vis.global.offwidth/offheight): 0 on
 * success; 1 on failure, message in smal_last_error (a missing libOSMesa names libosmesa6). */
int smal_render_new(const mjModel* m, int width, int height, smal_render** out);

/* Renders d (after mj_forward) from cam into rgb, width x height x 3 bytes, rows bottom-up,
 * with nlines extra capsules drawn over the model (11 values each: from x, y, z, to x, y, z,
 * radius, r, g, b, a; world frame, m): 0 on success, 1 on failure (message in
 * smal_last_error). */
int smal_render_frame(smal_render* r, const mjModel* m, mjData* d, const mjvCamera* cam,
                      const double* lines, int nlines, unsigned char* rgb);

/* Frees a renderer (NULL is ignored). */
void smal_render_free(smal_render* r);

#endif
