/* The reference control law of tailsitter_fmu/flight/control.py (Controller.__call__) and the
 * weathervane heading law of flight/heading.py, in C: per sample, the wind estimate, the heading,
 * the force-trim feedforward (Newton on the vehicle's own wrench, vehicle_eqs.h), the error state,
 * the gains interpolated in the scheduling airspeed, saturation and conditional integration.
 *
 * No FMI and no allocation here: the design (CtlDesign) points into the data file read at
 * instantiation (ctl_data.c), the state (CtlState) lives in the instance.  docs/controller_fmu.md
 * describes the law line by line against the Python, and where a new term (e.g. an actuator-lag
 * compensation) goes: ctl_law() computes u_ff and the feedback in separate, named steps. */
#ifndef CTL_LAW_H
#define CTL_LAW_H

#include "vehicle.h"

#define CTL_NZ 15          /* error state (12) + integral of the position error (3) */
#define CTL_NU 4           /* omega1, omega2, delta1, delta2 */
#define CTL_GAIN_COLS (1 + CTL_NU * CTL_NZ)   /* a row of the gain table: V, then K (4 x 15, row-major) */
#define CTL_TRIM_COLS 4    /* a row of the trim table: V, theta, omega, delta */

typedef struct {
    int weathervane;
    double engage_speed, release_speed, dead_band, max_rate, max_accel;   /* m/s, m/s, rad, rad/s, rad/s2 */
    double time_constant, wind_filter, blend_start, blend_end;            /* s, s, m/s, m/s */
} CtlHeadingLaw;

typedef struct {
    VehicleConst mc;               /* the vehicle the law was designed on (its wrench: the force trim) */
    double m, g;                   /* mass and gravity of that vehicle */
    double omega_max, delta_max, omega_min;
    double wind_tau, position_clip, integral_clip;
    CtlHeadingLaw heading;
    int n_trim;
    const double *trim;            /* n_trim x CTL_TRIM_COLS: level trim against airspeed, V increasing from ~0 (hover) */
    int n_gain;
    const double *gain;            /* n_gain x CTL_GAIN_COLS: scheduling airspeed and K, increasing V */
} CtlDesign;

/* The law's discrete state: what Controller and Weathervane keep between calls. */
typedef struct {
    double integral[3];
    double wind[3];
    double x_ff[3];                /* theta, omega, delta of the last feedforward (the Newton warm start) */
    double key[4];                 /* the rounded (vx, vz, fx, fz) of the last feedforward */
    double ff_res;
    double offset_seen;            /* the heading offset the integral was last rotated to */
    double hw_n, hw_e;             /* heading law: filtered wind */
    double target, offset, rate;   /* heading law: target heading, offset from the plan and its rate */
    int has_wind, has_ff, has_key, started, engaged;
} CtlState;

#define CTL_STATE_REALS 20         /* the doubles of CtlState, in the order of ctl_state_pack */
#define CTL_STATE_INTS 5

typedef struct {
    double pos[3], vel[3], acc[3];  /* NED */
    double yaw, yaw_rate;
    double vane_offset;             /* rad: the heading law's target is the air direction +- this (0: belly on) */
} CtlRef;

typedef struct {
    double pos[3], vb[3], om[3], q[4];
    double airspeed, alpha, beta;
} CtlObs;

typedef struct {
    double u[CTL_NU];               /* saturated: what the plant receives */
    double q_ref[4];
    double V_sched, theta_ref, bank_ref, trim_residual, yaw_ref, yaw_rate_ref;
} CtlOut;

void ctl_state_reset(CtlState *s);
void ctl_state_pack(const CtlState *s, double *reals, int *ints);
void ctl_state_unpack(CtlState *s, const double *reals, const int *ints);

/* Level trim (theta, omega, delta) at airspeed V: TrimTable.at (np.interp, V clamped to the table). */
void ctl_trim_at(const CtlDesign *d, double V, double x[3]);

/* One sample of the law with the step dt: s is updated only on success (0); non-zero (with a reason
 * in why) when the observation cannot be used (a zero quaternion) or the result is not finite. */
int ctl_law(const CtlDesign *d, CtlState *s, const CtlObs *y, const CtlRef *ref, double dt, CtlOut *out, char *why,
            size_t len);

/* ZYX Euler angles of the reference attitude (runner.reference_euler): at pitch +-90 deg roll 0 and
 * yaw = heading. */
void ctl_reference_euler(const double q[4], double heading, double rpy[3]);

/* The quaternion of yaw, then bank about x, then pitch about y: q_z(yaw) q_x(bank) q_y(theta). */
void ctl_reference_quat(double yaw, double bank, double theta, double q[4]);

#endif
