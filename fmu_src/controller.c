/* The TailSitter's reference controller as an FMU model (fmu_model.h): Co-Simulation only, no
 * continuous state.  At the start of every communication step [t, t + h] the law (ctl_law.c)
 * samples its inputs (the TailSitter's outputs at t) and the reference at t (a profile of
 * resources/controller.dat, or the cmd_* inputs with profile = 0), advances its discrete state by h
 * and holds the commands it computed over the step; they are the outputs at t + h.  A master that
 * steps the controller first and hands its outputs to the plant for the same step (Gauss-Seidel)
 * flies exactly the loop of tailsitter_fmu/flight/runner.py; a Jacobi master (libcosim) flies it
 * one step late.  docs/controller_fmu.md. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

typedef char check_state_reals[(MODEL_PERSIST_REALS == CTL_STATE_REALS) ? 1 : -1];
/* The code below walks these runs of the variable table by offset. */
#define CONSECUTIVE(a, b, c) ((VR_##b == VR_##a + 1) && (VR_##c == VR_##a + 2))
typedef char check_runs[(CONSECUTIVE(pos_n, pos_e, pos_d) && CONSECUTIVE(u, v, w) && CONSECUTIVE(p, q, r) &&
                         CONSECUTIVE(quat_w, quat_x, quat_y) && VR_quat_z == VR_quat_w + 3 &&
                         CONSECUTIVE(cmd_pos_n, cmd_pos_e, cmd_pos_d) && CONSECUTIVE(cmd_vel_n, cmd_vel_e, cmd_vel_d) &&
                         CONSECUTIVE(cmd_acc_n, cmd_acc_e, cmd_acc_d) && CONSECUTIVE(omega1, omega2, delta1) &&
                         VR_delta2 == VR_omega1 + 3 && CONSECUTIVE(ref_pos_n, ref_pos_e, ref_pos_d) &&
                         CONSECUTIVE(ref_vel_n, ref_vel_e, ref_vel_d)) ? 1 : -1];

static int profile_index(const FmuInstance *c) {   /* 0: the cmd_* inputs; an invalid parameter is 0 too */
    const int k = c->integer[VR_profile - INTEGER_VR_BASE];
    return (k >= 1 && k <= c->model.data.n_profiles) ? k : 0;
}

/* The reference at time t: the profile's row at t (exactly, on its time grid), linear between rows,
 * held beyond the ends; or the cmd_* inputs. */
static void reference(const FmuInstance *c, double t, CtlRef *ref, int *cut, int *phase) {
    const int k = profile_index(c);
    if (k == 0) {
        for (int i = 0; i < 3; i++) {
            ref->pos[i] = c->real[VR_cmd_pos_n + i];
            ref->vel[i] = c->real[VR_cmd_vel_n + i];
            ref->acc[i] = c->real[VR_cmd_acc_n + i];
        }
        ref->yaw = c->real[VR_cmd_yaw];
        ref->yaw_rate = c->real[VR_cmd_yaw_rate];
        ref->vane_offset = c->real[VR_cmd_vane_offset];
        *cut = 0;
        *phase = -1;
        return;
    }
    const CtlProfile *p = &c->model.data.profile[k - 1];
#define ROW(i) (p->rows + (size_t)(i) * CTL_PROFILE_COLS)
    const double tol = 1e-9 * fmax(1.0, fabs(t));
    int lo = 0;
    if (t + tol >= ROW(p->n - 1)[PR_T]) {
        lo = p->n - 1;
    } else if (t + tol > ROW(0)[PR_T]) {
        int hi = p->n - 1;   /* ROW(lo).t <= t + tol < ROW(hi).t */
        while (hi - lo > 1) {
            const int mid = lo + (hi - lo) / 2;
            if (ROW(mid)[PR_T] <= t + tol) lo = mid;
            else hi = mid;
        }
    }
    const double *a = ROW(lo);
    double s = 0.0;
    if (lo + 1 < p->n && fabs(t - a[PR_T]) > tol && t > a[PR_T]) s = (t - a[PR_T]) / (ROW(lo + 1)[PR_T] - a[PR_T]);
    const double *b = lo + 1 < p->n ? ROW(lo + 1) : a;
#undef ROW
    for (int i = 0; i < 3; i++) {
        ref->pos[i] = s == 0.0 ? a[PR_POS_N + i] : a[PR_POS_N + i] + s * (b[PR_POS_N + i] - a[PR_POS_N + i]);
        ref->vel[i] = s == 0.0 ? a[PR_VEL_N + i] : a[PR_VEL_N + i] + s * (b[PR_VEL_N + i] - a[PR_VEL_N + i]);
        ref->acc[i] = s == 0.0 ? a[PR_ACC_N + i] : a[PR_ACC_N + i] + s * (b[PR_ACC_N + i] - a[PR_ACC_N + i]);
    }
    ref->yaw = s == 0.0 ? a[PR_YAW] : a[PR_YAW] + s * (b[PR_YAW] - a[PR_YAW]);
    ref->yaw_rate = s == 0.0 ? a[PR_YAW_RATE] : a[PR_YAW_RATE] + s * (b[PR_YAW_RATE] - a[PR_YAW_RATE]);
    ref->vane_offset = a[PR_VANE_OFFSET];   /* a setting, not a trajectory: held from the row at or before t, as cut */
    *cut = a[PR_CUT] != 0.0;
    *phase = (int)a[PR_PHASE];
}

static void write_outputs(FmuInstance *c, const CtlRef *ref, const CtlOut *o, int active, int phase) {
    double *r = c->real;
    for (int i = 0; i < CTL_NU; i++) r[VR_omega1 + i] = o->u[i];
    for (int i = 0; i < 3; i++) {
        r[VR_ref_pos_n + i] = ref->pos[i];
        r[VR_ref_vel_n + i] = ref->vel[i];
    }
    double rpy[3] = {0.0, 0.0, 0.0};
    if (active) ctl_reference_euler(o->q_ref, o->yaw_ref, rpy);
    r[VR_ref_roll] = rpy[0];
    r[VR_ref_pitch] = rpy[1];
    r[VR_ref_yaw] = rpy[2];
    r[VR_ref_airspeed] = o->V_sched;
    r[VR_theta_ref] = o->theta_ref;
    r[VR_bank_ref] = o->bank_ref;
    r[VR_yaw_ref] = o->yaw_ref;
    r[VR_yaw_rate_ref] = o->yaw_rate_ref;
    r[VR_trim_residual] = o->trim_residual;
    c->integer[VR_phase - INTEGER_VR_BASE] = phase;
    c->integer[VR_active - INTEGER_VR_BASE] = active;
}

static void ctl_reset(FmuInstance *c) {
    ctl_state_reset(&c->model.st);
    c->model.sampled = 0;
}

static int ctl_check(const FmuInstance *c, char *msg, size_t len) {
    const int k = c->integer[VR_profile - INTEGER_VR_BASE];
    if (k < 0 || k > c->model.data.n_profiles) {
        snprintf(msg, len, "parameter profile = %d must be 0 (the cmd_* inputs) or 1 .. %d (the profiles of "
                           "resources/" CTL_DATA_FILE ")", k, c->model.data.n_profiles);
        return 1;
    }
    return 0;
}

static void ctl_setup(FmuInstance *c) { (void)c; }
static void ctl_start(FmuInstance *c) { ctl_reset(c); }
static void ctl_inputs(FmuInstance *c) { (void)c; }

/* Before the first sample: the level trim at the reference's air speed along its heading (no
 * feedback yet); afterwards the outputs hold the last sample and are not recomputed. */
static void ctl_outputs(FmuInstance *c) {
    if (c->model.sampled) return;
    CtlRef ref;
    int cut, phase;
    reference(c, c->time, &ref, &cut, &phase);
    CtlOut o;
    memset(&o, 0, sizeof o);
    if (!cut) {
        const CtlDesign *d = &c->model.data.design;
        const double cy = cos(ref.yaw), sy = sin(ref.yaw);
        const double vx = cy * ref.vel[0] + sy * ref.vel[1], vz = ref.vel[2];
        double x[3];
        ctl_trim_at(d, fmax(vx, 0.0), x);
        x[1] = fmin(fmax(x[1], d->omega_min), d->omega_max);
        x[2] = fmin(fmax(x[2], -d->delta_max), d->delta_max);
        o.u[0] = -x[1]; o.u[1] = x[1]; o.u[2] = x[2]; o.u[3] = x[2];
        ctl_reference_quat(ref.yaw, 0.0, x[0], o.q_ref);
        o.V_sched = hypot(vx, vz);
        o.theta_ref = x[0];
        o.yaw_ref = ref.yaw;
        o.yaw_rate_ref = ref.yaw_rate;
    }
    write_outputs(c, &ref, &o, !cut, phase);
}

static int ctl_step(FmuInstance *c, double t0, double t1, char *why, size_t len) {
    CtlRef ref;
    int cut, phase;
    reference(c, t0, &ref, &cut, &phase);
    CtlOut o;
    memset(&o, 0, sizeof o);
    if (!cut) {   /* with the propellers cut the law is not called (runner.py): outputs 0, state kept */
        const double *r = c->real;
        CtlObs y;
        for (int i = 0; i < 3; i++) {
            y.pos[i] = r[VR_pos_n + i];
            y.vb[i] = r[VR_u + i];
            y.om[i] = r[VR_p + i];
        }
        for (int i = 0; i < 4; i++) y.q[i] = r[VR_quat_w + i];
        y.airspeed = r[VR_airspeed];
        y.alpha = r[VR_alpha];
        y.beta = r[VR_beta];
        if (ctl_law(&c->model.data.design, &c->model.st, &y, &ref, t1 - t0, &o, why, len) != 0) return 1;
    }
    write_outputs(c, &ref, &o, !cut, phase);
    c->model.sampled = 1;
    return 0;
}

static void ctl_save(const FmuInstance *c, double *reals, int *ints) {
    ctl_state_pack(&c->model.st, reals, ints);
    ints[CTL_STATE_INTS] = c->model.sampled;
}

static void ctl_load(FmuInstance *c, const double *reals, const int *ints) {
    ctl_state_unpack(&c->model.st, reals, ints);
    c->model.sampled = ints[CTL_STATE_INTS] ? 1 : 0;
}

static void *data_alloc(void *ctx, size_t size) { return fmu_alloc((const FmuInstance *)ctx, size); }
static void data_free(void *ctx, void *p) { fmu_release((const FmuInstance *)ctx, p); }

static int ctl_load_resources(FmuInstance *c, const char *dir, char *msg, size_t len) {
    return ctl_data_load(dir, &c->model.data, data_alloc, data_free, c, msg, len);
}

static void ctl_free_resources(FmuInstance *c) {
    fmu_release(c, c->model.data.values);
    c->model.data.values = NULL;
}

const FmuModel FMU_MODEL = {ctl_reset, ctl_check, ctl_setup, ctl_start, ctl_inputs, ctl_outputs, ctl_step,
                            ctl_save, ctl_load, NULL, NULL, NULL, NULL, ctl_load_resources, ctl_free_resources};
