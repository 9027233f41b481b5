/* The phi-theory tilt-body vehicle (Lustosa, Defay, Moschetta, JGCD 2019, Sec. VI).
 *
 * A small model file with no FMI in it: parameter checks, derived constants, the right-hand side
 * of the 13-state equations of motion (Eqs. 90, 92, 97-99) and the outputs.  All state lives in
 * the caller's instance; nothing here allocates or keeps globals.
 */
#ifndef TAILSITTER_MODEL_H
#define TAILSITTER_MODEL_H

#include <stddef.h>

#include "variables.h"

/* State vector: NED position, body velocity (inertial, in body axes), body rates, quaternion. */
enum {
    X_PN = 0, X_PE, X_PD,
    X_U, X_V, X_W,
    X_P, X_Q, X_R,
    X_QW, X_QX, X_QY, X_QZ,
    NX
};

typedef struct { double a[3][3]; } M3;   /* row-major 3x3 (a struct keeps const-correctness in C99) */

/* Constants derived once from the parameters at fmi2ExitInitializationMode. */
typedef struct {
    double m, rho, g;
    M3 J, Jinv;
    double Jp_diff;              /* Jpx - Jpn (Eq. 88) */
    double kf, km;
    double Bd[3];                /* diag(b, c, b), Eq. 11 */
    double half_area;            /* S/2: each half wing sees the freestream */
    double wash[2];              /* (S_wet/2)/(2 Sp): propwash factor of half wing i (Eq. 79) */
    M3 Phi_fv, Phi_fw, Phi_mv, Phi_mw; /* Eq. 20 */
    M3 Xf, Xm;                   /* [xi_f x], [xi_m x] (Eq. 95) */
    double prop_pos[2][3];       /* p_i */
    double arm[2][3];            /* a_i */
    double phi;                  /* Eq. 17 */
} ModelConst;

typedef struct {
    double omega[2];   /* saturated propeller speeds, rad/s */
    double delta[2];   /* saturated elevon deflections, rad */
    double wind[3];    /* NED wind, m/s */
} ModelInputs;

/* Wrench and derived quantities of one right-hand-side evaluation. */
typedef struct {
    double F[3];       /* aerodynamic + propulsive force, body axes (no gravity) */
    double M[3];       /* total moment about the CG, body axes */
    double thrust[2];
    double v_air[3];   /* air-relative velocity, body axes */
    M3 R;              /* body -> NED rotation of the normalised quaternion */
} ModelWrench;

/* Returns 0 if the parameters are acceptable; otherwise writes a message naming the parameter and
 * its value into msg and returns non-zero. */
int model_check(const double *real, const int *integer, char *msg, size_t msg_len);

void model_setup(ModelConst *mc, const double *real);

void model_initial_state(const double *real, double x[NX]);

/* dx = f(x, u, wind); wrench may be NULL. */
void model_rhs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double dx[NX],
               ModelWrench *wrench);

/* Writes every output variable of the variable table into real[]. */
void model_outputs(const ModelConst *mc, const ModelInputs *in, const double x[NX], double *real);

/* Rescales the quaternion part of x to unit norm (Eq. 4); a zero quaternion becomes identity. */
void model_normalize(double x[NX]);

#endif
