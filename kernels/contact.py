"""Contact laws of the study (spec section 2) as pure Taichi functions.

Each function takes plain values and returns plain values, so a law can be
tested on two particles without a neighbour list. Conventions: ``n`` is the
unit vector from j to i, ``overlap`` = R_i + R_j - |x_i - x_j| (> 0 in contact),
``rel_velocity`` is V_ij, the velocity of i's surface relative to j's at the
contact point, and forces are those on i (j feels the opposite).
"""
import taichi as ti


@ti.func
def surface_relative_velocity(v_i, v_j, w_i, w_j, r_i, r_j, n):
    """V_ij = v_i - v_j - (R_i w_i + R_j w_j) x n."""
    return v_i - v_j - (r_i * w_i + r_j * w_j).cross(n)


@ti.func
def normal_force(overlap, normal_speed, k_n, gamma_n, m_eff, clamp: ti.template()):
    """Signed magnitude of the normal force along n: k_n zeta - 2 gamma_n m_eff (V.n).

    Unclamped by default: the brief attraction at the end of a collision is what
    makes the duration exactly t_c and the restitution exactly epsilon."""
    f = k_n * overlap - 2.0 * gamma_n * m_eff * normal_speed
    if ti.static(clamp):
        f = ti.max(f, 0.0)
    return f


@ti.func
def rotate_history(beta, n):
    """Project the tangential spring onto the current tangent plane, keeping its
    length, so a rolling or tumbling contact keeps the stored stretch."""
    length = beta.norm()
    in_plane = beta - beta.dot(n) * n
    in_plane_length = in_plane.norm()
    out = in_plane * 0.0
    if in_plane_length > 0.0:
        out = in_plane * (length / in_plane_length)
    return out


@ti.func
def tangential_force(beta, v_t, dt, k_t, gamma_t, m_eff, mu, normal_force_magnitude):
    """Linear tangential spring-dashpot capped by Coulomb friction.

    Returns (f_t, beta_new). ``beta`` is the spring stretch already rotated
    into the tangent plane; it is advanced by v_t dt. When the trial force
    exceeds mu |f_n| the contact slides: f_t is scaled to the cone and the
    stretch is reset to the value that reproduces it, so that sticking
    resumes without a jump."""
    stretched = beta + v_t * dt
    damping = 2.0 * gamma_t * m_eff * v_t
    f_t = -k_t * stretched - damping
    limit = mu * normal_force_magnitude
    # the square root only where the trial force may leave the cone: most
    # contacts stick, and the slack (far above the rounding of the squares,
    # in f32 too) keeps every decision the one |f_t| > limit makes
    if f_t.norm_sqr() > limit * limit * (1.0 - 1e-6):
        f_norm = f_t.norm()
        if f_norm > limit:
            f_t = f_t * (limit / f_norm)
            stretched = -(f_t + damping) / k_t
    return f_t, stretched


@ti.func
def effective_mass(m_i, m_j, j_is_kinematic, kinematic_infinite: ti.template()):
    """m_i m_j / (m_i + m_j); a kinematic partner counts as infinitely heavy
    unless ``kinematic_infinite`` is False (then its own sphere mass is used)."""
    m = m_i * m_j / (m_i + m_j)
    if ti.static(kinematic_infinite):
        if j_is_kinematic:
            m = m_i
    return m
