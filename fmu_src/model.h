/* The phi-theory tilt-body vehicle (Lustosa, Defay, Moschetta, JGCD 2019, Sec. VI).
 *
 * A small model file with no FMI in it: parameter checks, derived constants, the right-hand side
 * of the equations of motion (Eqs. 90, 92, 97-99; the paper's 13 states and 4 actuator lag states)
 * and the outputs.  All state lives in the caller's instance; nothing here allocates or keeps globals.
 */
#ifndef TAILSITTER_MODEL_H
#define TAILSITTER_MODEL_H

#include <stddef.h>

#include "variables.h"
#include "vehicle.h"

/* State vector: NED position, body velocity (inertial, in body axes), body rates, quaternion (the
 * paper's 13 states), then the actuator lag states (propeller speeds, elevon deflections), which
 * only move with actuator_dynamics = 1 (docs/model.md, "Beyond the paper"). */
enum {
    X_PN = 0, X_PE, X_PD,
    X_U, X_V, X_W,
    X_P, X_Q, X_R,
    X_QW, X_QX, X_QY, X_QZ,
    NX_PAPER,
    X_W1 = NX_PAPER, X_W2, X_D1, X_D2,
    NX
};

#define N_CONTACT 4             /* ground contact points: two wing tips, two tail fins (trailing edge) */

/* Constants derived once from the parameters at fmi2ExitInitializationMode: the paper's vehicle
 * (VehicleConst, M3 and the vehicle's parameter rules: vehicle.h, shared with the controller's force
 * trim), then the features beyond the paper. */
typedef struct {
    VehicleConst vc;             /* the paper's vehicle: its wrench's constants, m, g, J (vehicle.h) */
    /* Beyond the paper (docs/model.md): each off by default. */
    int act_on;                  /* actuator_dynamics */
    double tau_omega, tau_delta, rate_max;
    double imu[3];               /* IMU position from the CG, body axes */
    int ground_on;               /* ground_contact */
    double ground_d, k_ground, c_ground, mu, v_slip;
    double contact[N_CONTACT][3];   /* contact points from the CG, body axes */
} ModelConst;

typedef struct {
    double omega[2];   /* saturated propeller speeds, rad/s */
    double delta[2];   /* saturated elevon deflections, rad */
    double wind[3];    /* NED wind, m/s */
} ModelInputs;

#define N_MODEL_INPUTS 7        /* omega1, omega2, delta1, delta2, wind_n, wind_e, wind_d */
#define QUAT_RESTORE_RATE 1.0    /* 1/s, the restoring term of the quaternion kinematics (model_eqs.h) */
#define WIND_LIMIT 1000.0        /* m/s: |wind_*| beyond this is refused (incompressible flow, Sec. III.A) */
#define SPEED_LIMIT 1000.0       /* m/s: |u0|, |v0|, |w0| beyond this are refused */
#define RATE_LIMIT 1000.0        /* rad/s: |p0|, |q0|, |r0| beyond this are refused */
#define POSITION_LIMIT 1e9       /* m: |pos_*0| beyond this are refused */
#define IMU_LIMIT 10.0           /* m: |imu_*| beyond this are refused (an IMU 10 m from the CG is a unit error) */
#define MAX_INITIAL_PENETRATION 0.05   /* m: with ground_contact = 1, no contact point may start deeper */

/* Returns 0 if the parameters are acceptable; otherwise writes a message naming the parameter and
 * its value into msg and returns non-zero. */
int model_check(const double *real, const int *integer, char *msg, size_t msg_len);

/* The vehicle parameters out of the variable table's values (by value reference). */
void model_vehicle_params(const double *real, VehicleParams *vp);

void model_setup(ModelConst *mc, const double *real, const int *integer);

/* The initial state from the parameters; the actuator lag states start at the saturated inputs. */
void model_initial_state(const double *real, double x[NX]);

/* The number of states the integrators advance: NX with actuator dynamics, else the paper's 13 (the
 * lag states then have derivative 0 and stay out of the error norm: docs/model.md). */
int model_active_states(const ModelConst *mc);

/* The ground contact points (body axes, from the CG) from the geometry parameters. */
void model_contact_points(const double *real, double pts[N_CONTACT][3]);

/* The equations (model_eqs.h) for real numbers: dx = f(x, u); out, if not NULL, receives every output
 * and derivative variable at its value reference. */
void model_eval(const ModelConst *mc, const double u[N_MODEL_INPUTS], const double x[NX], double dx[NX],
                double *out);

/* The same equations for complex numbers (complex-step differentiation, model_cs.c). */
#include <complex.h>
void model_eval_cs(const ModelConst *mc, const double complex u[N_MODEL_INPUTS], const double complex x[NX],
                   double complex dx[NX], double complex *out);

void model_pack_inputs(const ModelInputs *in, double u[N_MODEL_INPUTS]);

/* dx = f(x, u, wind). */
void model_rhs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double dx[NX]);

/* Writes every output and derivative variable of the variable table into real[]. */
void model_outputs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double *real);

/* Rescales the quaternion part of x to unit norm (Eq. 4); a zero quaternion becomes identity. */
void model_normalize(double x[NX]);

#endif
