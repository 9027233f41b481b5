/* The vehicle without any FMI in it: its parameters (VehicleParams, one double per parameter of the
 * variable table's "vehicle" group, generated into vehicle_params.h), the constants derived from
 * them (VehicleConst) and their checks.  Shared by the TailSitter model (model.c) and by the
 * controller's force trim (ctl_law.c), which evaluates the same wrench (vehicle_eqs.h): the physics
 * is written once.  Equation numbers: Lustosa, Defay, Moschetta, JGCD 2019. */
#ifndef VEHICLE_H
#define VEHICLE_H

#include <stddef.h>

#include "vehicle_params.h"

typedef struct { double a[3][3]; } M3;   /* row-major 3x3 (a struct keeps const-correctness in C99) */

/* Constants derived once from the parameters. */
typedef struct {
    double m, rho, g;
    M3 J, Jinv;
    double Jp_diff;              /* Jpx - Jpn (Eq. 88) */
    double Jpx;                  /* propeller inertia about b1 (Eq. 85: the spin-up torque, with lag states) */
    double kf, km;
    double Bd[3];                /* diag(b, c, b), Eq. 11 */
    double half_area;            /* S/2: each half wing sees the freestream */
    double wash[2];              /* (S_wet/2)/(2 Sp): propwash factor of half wing i (Eq. 79) */
    M3 Phi_fv, Phi_fw, Phi_mv, Phi_mw; /* Eq. 20 */
    M3 Xf, Xm;                   /* [xi_f x], [xi_m x] (Eq. 95) */
    double prop_pos[2][3];       /* p_i */
    double arm[2][3];            /* a_i */
    double phi;                  /* Eq. 17 */
} VehicleConst;

/* The constant Phi of Eq. 20 for the thin-airfoil class (Eqs. 60, 62, 65, 67-68, Sec. IV.C). */
void vehicle_phi(const VehicleParams *vp, M3 *Phi_fv, M3 *Phi_fw, M3 *Phi_mv, M3 *Phi_mw);

/* The rules of the vehicle parameters (the vehicle part of the TailSitter's parameter check, with
 * the same messages): 0 if acceptable, else a message naming the parameter and its value. */
int vehicle_check(const VehicleParams *vp, char *msg, size_t len);

void vehicle_setup(VehicleConst *mc, const VehicleParams *vp);

#endif
