"""Three-wheeler drivetrain and axle loads (layout ``three_wheeler``, paper 2, MODEL.md sec. 7).

One free front wheel, two driven rear wheels. The motor (the kernel's
inverter + BLDC electrical model) drives the differential carrier through a
reduction gear of ratio ``G`` (motor speed / carrier speed); an ideal open
differential splits the carrier torque equally between the two rear half
shafts. Shafts and gears are rigid and lossless apart from the motor's viscous
friction. Symbols and units (SI)::

    G     gear ratio, 1                  Jm   motor rotor inertia, kg m^2
    Js    drive shaft + carrier inertia at carrier speed, kg m^2
    Jw    inertia of EACH wheel, kg m^2  r    wheel radius, m
    Bm    motor viscous friction, N m s/rad
    wc    carrier speed, rad/s           wd   half the rear speed difference, rad/s
    wl = wc - wd, wr = wc + wd           rear left / right wheel speeds, rad/s
    wf    front wheel speed, rad/s       V    vehicle speed, m/s
    Te    motor electromagnetic torque (at the motor shaft), N m

Referred to the carrier, the motor is an ideal gear away: its speed is
``G*wc``, its electrical angle ``p*G*theta_c``, its back-EMF
``Ke*G*wc*F`` and its torque on the carrier ``G*Te``; its inertia and friction
appear as ``G^2*Jm`` and ``G^2*Bm``. The kernel therefore runs the unchanged
motor equations with the carrier-referred constants ``G*Ke``, ``G*Kt``,
``G*p`` (see :func:`carrier_referred`).

Equations of motion (Lagrange, with the kinetic energy
``1/2*(G^2 Jm + Js)*wc^2 + 1/2*Jw*(wl^2 + wr^2 + wf^2) + 1/2*m*V^2``)::

    (G^2 Jm + Js + 2 Jw) dwc/dt = G*Te - G^2 Bm wc - r (Fxl + Fxr) - (Mrl + Mrr)
    2 Jw dwd/dt                 = r (Fxl - Fxr) + (Mrl - Mrr)
    Jw dwf/dt                   = -r Fxf - Mrf
    m dV/dt                     = Fxf + Fxl + Fxr - Faex - m g sin(slope)

Each tire force ``Fxk`` is the Magic Formula force (:mod:`.tire`) at the
wheel's regularised slip ``slip_ratio(r*wk, V, v_eps)`` and normal load; the
rolling resistance acts on every wheel as a torque
``Mrk = f_r*Fzk*r*tanh(r*wk/v_rr)`` (smooth through standstill). An open
differential transmits the same torque to both sides, so on a symmetric road
``wd`` stays at zero and both rear wheels turn at the same speed.

Normal loads (MODEL.md sec. 7 incline formulas with the longitudinal load
transfer of the acceleration and drag, and the aerodynamic lift at the
CoG); ``l1`` CoG to front axle, ``l2`` CoG to rear axle, ``L = l1 + l2``::

    Fzf = (m g cos(t) l2 - h (m dV/dt + Faex + m g sin(t))) / L - Faez l2 / L
        = N l2 / L - (h / L) (Fxf + Fxl + Fxr),        N = m g cos(t) - Faez
    Fzl = Fzr = (N - Fzf) / 2

The longitudinal model has no roll, so both rear wheels carry the same load.
At rest held on a slope (tire forces summing to ``m g sin(t)``) this gives
paper 2's ``Wf = m g (l2 cos t - h sin t)/L`` and ``Wr = m g (l1 cos t + h sin
t)/(2 L)``. The tire forces depend on the loads, so the loads are implicit:
:func:`axle_loads_and_forces` solves them.
"""

from numba import njit

from halfev_ros.model.plant.tire import tire_force


def carrier_referred(gear_ratio, emf_constant, torque_constant, pole_pairs, motor_inertia,
                     driveshaft_inertia, viscous_friction):
    """Motor constants referred to the differential carrier through an ideal gear of ratio G.

    :returns: dict with ``ke`` = G*Ke [V s/rad], ``kt`` = G*Kt [N m/A],
        ``poles`` = G*p (electrical rad per carrier rad), ``inertia`` =
        G^2*Jm + Js [kg m^2] and ``friction`` = G^2*Bm [N m s/rad]
    """
    g = float(gear_ratio)
    return {
        "ke": g * emf_constant,
        "kt": g * torque_constant,
        "poles": g * pole_pairs,
        "inertia": g * g * motor_inertia + driveshaft_inertia,
        "friction": g * g * viscous_friction,
    }


@njit(cache=True, error_model="numpy")
def _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, fzf, n_total):
    """(Fxf, Fxl, Fxr) [N] at front load ``fzf`` and rear loads (n_total - fzf)/2 [N]."""
    fzr = 0.5 * (n_total - fzf)
    return (tire_force(tire_model, slip_f, fzf, coeffs),
            tire_force(tire_model, slip_l, fzr, coeffs),
            tire_force(tire_model, slip_r, fzr, coeffs))


@njit(cache=True, error_model="numpy")
def axle_loads_and_forces(tire_model, coeffs, slip_f, slip_l, slip_r, n_total, rear_arm, k, guess):
    """Normal loads with load transfer and the three tire forces at these loads.

    Solves ``G(Fzf) = Fzf - N*rear_arm + k*(Fxf + Fxl + Fxr) = 0`` with
    ``rear_arm = l2/L`` and ``k = h/L`` (module docstring), the rear loads
    being ``(N - Fzf)/2``. A Newton step with the load-proportional slope
    ``dFx/dFz ~ Fx/Fz`` (exact for a load-proportional tire), then secant
    steps to a change below 1e-12*N; the forces of the last evaluated load are
    scaled to the converged one (Fx ~ Fz locally, within the same tolerance).
    The front load is kept within [0, N].

    :param n_total: N = m g cos(slope) - Faez [N]
    :param guess: start value of Fzf [N] (the previous solution; <= 0: static load)
    :returns: (Fzf, Fz of EACH rear wheel, Fxf, Fxl, Fxr), all in N
    """
    if n_total <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    tol = 1e-12 * n_total
    f0 = guess if guess > 0.0 and guess < n_total else n_total * rear_arm
    a0, b0, c0 = _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, f0, n_total)
    g0 = f0 - n_total * rear_arm + k * (a0 + b0 + c0)
    r0 = 0.5 * (n_total - f0)
    slope = 1.0 + k * (a0 / f0 - (b0 + c0) / (2.0 * r0 if r0 > 0.0 else 1.0))
    f1 = f0 - g0 / slope if slope > 0.1 else f0 - g0
    for _ in range(30):
        if f1 < 0.0:
            f1 = 0.0
        elif f1 > n_total:
            f1 = n_total
        if abs(f1 - f0) <= tol:
            r1 = 0.5 * (n_total - f1)
            sf = f1 / f0 if f0 > 0.0 else 0.0
            sr = r1 / r0 if r0 > 0.0 else 0.0
            return f1, r1, a0 * sf, b0 * sr, c0 * sr
        a1, b1, c1 = _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, f1, n_total)
        g1 = f1 - n_total * rear_arm + k * (a1 + b1 + c1)
        if g1 == g0:
            return f1, 0.5 * (n_total - f1), a1, b1, c1
        f2 = f1 - g1 * (f1 - f0) / (g1 - g0)
        f0 = f1
        g0 = g1
        r0 = 0.5 * (n_total - f0)
        a0, b0, c0 = a1, b1, c1
        f1 = f2
    a1, b1, c1 = _ground_forces(tire_model, coeffs, slip_f, slip_l, slip_r, f1, n_total)
    return f1, 0.5 * (n_total - f1), a1, b1, c1
