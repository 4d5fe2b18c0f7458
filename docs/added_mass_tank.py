#!/usr/bin/env python3
"""
Potential-flow added mass of a circular cylinder translating inside a closed
rectangular tank (2D, inviscid, incompressible).  Reference numbers for tisph.

    fluid region  F = [0,Lx] x [0,Ly]  minus the disc |z - zc| < R
    Laplace(phi) = 0 in F,   dphi/dn = 0 on the tank walls,
    dphi/dn = U n_x on the cylinder (n = unit normal pointing out of the body)

    m_a = -rho * oint_cyl phi n_x ds / U = 2 T / U^2     (T = kinetic energy)
    C_a = m_a / (rho pi R^2)                          (C_a = 1 unbounded)

(Equivalently m_a = rho oint phi n'_x ds / U with n' = -n, the normal
pointing out of the *fluid*, i.e. into the cylinder; same number, > 0.)

Two independent methods, standard library only:

  A  Boundary element method: direct boundary integral equation for the
     interior Neumann problem of the doubly connected fluid region; constant
     straight panels on the four walls and on the (polygonal) circle, exact
     analytic panel integrals of ln r and d(ln r)/dn, collocation at panel
     midpoints, constant null space removed by a bordered (Lagrange
     multiplier) system, own Gaussian elimination.  Convergence in the panel
     number with Richardson (h^2, h^4) extrapolation.

  B  Method of images: the Neumann walls generate a doubly periodic image
     lattice (periods 2Lx, 2iLy) with four image families; the lattice sums
     are elliptic functions (Weierstrass zeta / p and derivatives), evaluated
     by exponentially convergent row (Fourier) sums.  The cylinder boundary
     condition (circle theorem) closes a linear system for the multipole
     coefficients, truncated at order K and converged in K.

Run:  python3 docs/added_mass_tank.py          (full tables, ~30-60 s)
      python3 docs/added_mass_tank.py --quick  (coarser BEM, a few seconds)
      python3 docs/added_mass_tank.py --csv > data/cylinder_added_mass_tank.csv
                                               (the table tisph compares with)
"""
import cmath
import math
import sys
import time
from fractions import Fraction

PI = math.pi

# ============================================================================
#  Method B: images / elliptic lattice sums
# ============================================================================

_COT = [[0, 1]]  # d^m/dx^m cot(x) as an integer polynomial in c = cot(x)


def _cot_poly(m):
    while len(_COT) <= m:
        q = _COT[-1]
        dq = [k * q[k] for k in range(1, len(q))]
        r = [0] * (len(dq) + 2)
        for i, a in enumerate(dq):      # d/dx p(c) = p'(c) * (-(1 + c^2))
            r[i] -= a
            r[i + 2] -= a
        _COT.append(r)
    return _COT[m]


def row_sum(n, v, L):
    """R_n(v) = sum_{m in Z} (v - m L)^(-n), n >= 2.

    R_n = (-1)^(n-1)/(n-1)! d^(n-1)/dv^(n-1) [ (pi/L) cot(pi v / L) ].
    |Im v| >= L/4: Fourier (q-)series of cot; otherwise closed form as a
    polynomial in cot."""
    if abs(v.imag) >= 0.25 * L:
        sgn = 1.0
        if v.imag < 0:                  # R_n(v) = (-1)^n R_n(-v)
            v, sgn = -v, (-1.0) ** n
        q = cmath.exp(2j * PI * v / L)
        a = 2j * PI / L
        pref = (-1) ** (n - 1) / math.factorial(n - 1) * (-a)
        s, qk, k = 0j, q, 1
        while True:
            t = (a * k) ** (n - 1) * qk
            s += t
            if k > 3 and abs(t) <= 1e-18 * abs(s):
                break
            k += 1
            qk *= q
            if k > 20000:
                raise RuntimeError("row sum did not converge")
        return sgn * pref * s
    x = PI * v / L
    c = cmath.cos(x) / cmath.sin(x)
    p = 0j
    for coef in reversed(_cot_poly(n - 1)):
        p = p * c + coef
    return (-1) ** (n - 1) / math.factorial(n - 1) * (PI / L) ** n * p


_BERN = [Fraction(1)]


def zeta_even(n):
    """Riemann zeta(n), n even >= 2, exactly from Bernoulli numbers."""
    while len(_BERN) <= n:
        m = len(_BERN)
        _BERN.append(-sum(math.comb(m + 1, k) * _BERN[k] for k in range(m)) / (m + 1))
    k = n // 2
    return float((-1) ** (k + 1) * _BERN[n] * Fraction(1, 2 * math.factorial(n))) * (2 * PI) ** n


class Lattice:
    """Sums over Lambda = {2 Lx m + 2 i Ly j}.

    E_n(w) = sum_T (w - T)^(-n), n >= 2, summed row by row (rows along x,
    each row in closed form).  For n = 2 this is Weierstrass p(w) + const;
    the constant cancels in every combination used below (the four image
    families of a simple pole have residues summing to zero)."""

    def __init__(self, Lx, Ly):
        self.L, self.P = 2.0 * Lx, 2.0 * Ly
        self.jmax = 2 + int(40.0 * Lx / Ly / PI)  # rows decay like e^{-2 pi |j| P / L}

    def E(self, n, w):
        return sum(row_sum(n, w - 1j * self.P * j, self.L)
                   for j in range(-self.jmax, self.jmax + 1))

    def Ereg0(self, n):
        """sum_{T != 0} (-T)^(-n), same summation convention."""
        if n % 2:
            return 0j
        s = complex(2.0 * zeta_even(n) / self.L ** n)
        for j in range(1, self.jmax + 1):
            s += 2.0 * row_sum(n, -1j * self.P * j, self.L)   # rows +j and -j equal (n even)
        return s


def _solve_real(A, b):
    """Gaussian elimination with partial pivoting (dense, in place on copies)."""
    n = len(A)
    M = [row[:] + [b[i]] for i, row in enumerate(A)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(M[i][k]))
        M[k], M[p] = M[p], M[k]
        rk = M[k]
        piv = rk[k]
        tail = rk[k:]
        for i in range(k + 1, n):
            ri = M[i]
            f = ri[k] / piv
            if f != 0.0:
                ri[k:] = [x - f * y for x, y in zip(ri[k:], tail)]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        ri = M[i]
        x[i] = (ri[n] - sum(ri[j] * x[j] for j in range(i + 1, n))) / ri[i]
    return x


class ImageSolution:
    """Multipole/image solution for the cylinder in the rectangle.

    Complex potential w = phi + i psi, zeta = z - z0, body singular part
        s(zeta) = sum_{k=1..K} c_k zeta^-k ,
    its wall images (reflections z -> conj z, -conj z + 2Lx, conj z + 2iLy ...)
        W(z) = sum_k [ c_k E_k(z - z0) + (-1)^k c_k E_k(z + z0)
                       + conj(c_k) E_k(z - conj z0) + (-1)^k conj(c_k) E_k(z + conj z0) ]
    (E_1 = Weierstrass zeta: the 4 families have zero total residue, so W is elliptic,
    hence satisfies psi = const on all four walls).  Regular part at z0:
        f(zeta) = W - s = sum_j a_j zeta^j ,
    circle theorem for the translating body:  c_k = R^{2k} conj(a_k) - U R^2 delta_k1.
    C_a = 1 - 2 Re(a_1) / U."""

    def __init__(self, R, Lx, Ly, xc, yc, K=12, U=1.0):
        self.R, self.Lx, self.Ly, self.U, self.K = R, Lx, Ly, U, K
        self.z0 = z0 = complex(xc, yc)
        self.lat = lat = Lattice(Lx, Ly)
        En = {}
        for n in range(2, 2 * K + 1):
            En[n] = (lat.Ereg0(n), lat.E(n, 2 * z0), lat.E(n, 2j * yc), lat.E(n, complex(2 * xc)))
        self.En = En

        def a_of_c(c):
            a = [0j] * (K + 1)
            for j in range(1, K + 1):
                s = 0j
                for k in range(1, K + 1):
                    if c[k] == 0:
                        continue
                    e0, eA, eB, eC = En[k + j]
                    sg = (-1) ** k
                    ck, cc = c[k], c[k].conjugate()
                    s += (-1) ** j * math.comb(k + j - 1, j) * (
                        ck * e0 + sg * ck * eA + cc * eB + sg * cc * eC)
                a[j] = s
            return a
        self.a_of_c = a_of_c

        # real-linear system  c = T(c) + b,  unknowns Re/Im c_1..c_K
        def T(c):
            a = a_of_c(c)
            return [0j] + [R ** (2 * k) * a[k].conjugate() for k in range(1, K + 1)]

        nun = 2 * K
        cols = []
        for i in range(nun):
            c = [0j] * (K + 1)
            c[1 + i // 2] = 1.0 if i % 2 == 0 else 1j
            t = T(c)
            cols.append([v for k in range(1, K + 1) for v in (t[k].real, t[k].imag)])
        A = [[(1.0 if r == s else 0.0) - cols[s][r] for s in range(nun)] for r in range(nun)]
        b = [0.0] * nun
        b[0] = -U * R * R
        x = _solve_real(A, b)
        self.c = [0j] + [complex(x[2 * k], x[2 * k + 1]) for k in range(K)]
        self.a = a_of_c(self.c)
        self.Ca = 1.0 - 2.0 * self.a[1].real / U

    def velocity(self, z):
        """u - i v = W'(z) at a point of the fluid (body singular part included)."""
        lat, z0, s = self.lat, self.z0, 0j
        for k in range(1, self.K + 1):
            ck = self.c[k]
            if ck == 0:
                continue
            sg, cc = (-1) ** k, ck.conjugate()
            s += -k * (ck * lat.E(k + 1, z - z0) + sg * ck * lat.E(k + 1, z + z0)
                       + cc * lat.E(k + 1, z - z0.conjugate())
                       + sg * cc * lat.E(k + 1, z + z0.conjugate()))
        return s

    def bc_residual(self, nsamp=40):
        """max |normal velocity error| / U on walls and cylinder."""
        Lx, Ly, U, R = self.Lx, self.Ly, self.U, self.R
        res_w = 0.0
        for i in range(nsamp):
            t = (i + 0.5) / nsamp
            res_w = max(res_w, abs(self.velocity(complex(t * Lx, 0.0)).imag),
                        abs(self.velocity(complex(t * Lx, Ly)).imag),
                        abs(self.velocity(complex(0.0, t * Ly)).real),
                        abs(self.velocity(complex(Lx, t * Ly)).real))
        res_b = 0.0
        for i in range(nsamp):
            th = 2 * PI * (i + 0.5) / nsamp
            e = cmath.exp(1j * th)
            un = (self.velocity(self.z0 + R * e) * e).real
            res_b = max(res_b, abs(un - U * math.cos(th)))
        return res_w / U, res_b / U


def channel_images(R, H, K=12, U=1.0):
    """Cylinder centred between two infinite walls y = +-H/2 (independent code
    path: zeta values only).  Images of c_k zeta^-k: c_k at 2 i n H, conj(c_k)
    at i(2n+1)H.  Returns C_a."""
    def S(m, parity):     # sum over n != 0 with given parity of (-i n H)^-m
        if m % 2:
            return 0.0
        z = zeta_even(m)
        tot = 2.0 * z * (2.0 ** -m if parity == 0 else 1.0 - 2.0 ** -m)
        return tot * ((-1j * H) ** -m).real
    c = [0j] * (K + 1)
    c[1] = -U * R * R
    for _ in range(200):
        a = [0j] * (K + 1)
        for j in range(1, K + 1):
            a[j] = sum((-1) ** j * math.comb(k + j - 1, j) *
                       (c[k] * S(k + j, 0) + c[k].conjugate() * S(k + j, 1)) for k in range(1, K + 1))
        cn = [0j] + [R ** (2 * k) * a[k].conjugate() for k in range(1, K + 1)]
        cn[1] -= U * R * R
        if max(abs(x - y) for x, y in zip(cn, c)) < 1e-17:
            c = cn
            break
        c = cn
    return 1.0 - 2.0 * a[1].real / U


# ============================================================================
#  Method A: boundary element method
# ============================================================================
# Panels are (x1, y1, x2, y2) oriented with the fluid on the LEFT; the normal
# nu = (t_y, -t_x) then points out of the fluid (outward on the tank walls,
# into the cylinder on the body).

def tank_panels(Lx, Ly, h, half, mult=1):
    """Wall panels.  Bottom/top edges get mult*round(Lx/h) equal panels, each
    vertical edge 2*mult*round(Ly/(2h)) (split at y = Ly/2), so that doubling
    mult refines every panel exactly by 2 and the full and mirror-symmetric
    discretisations coincide.  half=True: only the part y <= Ly/2."""
    nx = mult * max(1, int(round(Lx / h)))
    ny = mult * max(1, int(round(0.5 * Ly / h)))
    if half:
        edges = [((0, 0), (Lx, 0), nx), ((Lx, 0), (Lx, Ly / 2), ny), ((0, Ly / 2), (0, 0), ny)]
    else:
        edges = [((0, 0), (Lx, 0), nx), ((Lx, 0), (Lx, Ly), 2 * ny),
                 ((Lx, Ly), (0, Ly), nx), ((0, Ly), (0, 0), 2 * ny)]
    P = []
    for (x1, y1), (x2, y2), n in edges:
        for i in range(n):
            a, b = i / n, (i + 1) / n
            P.append((x1 + a * (x2 - x1), y1 + a * (y2 - y1), x1 + b * (x2 - x1), y1 + b * (y2 - y1)))
    return P


def circle_panels(xc, yc, R, N, fluid_outside=True, half=False):
    """Inscribed N-gon (vertices on the circle).  half=True: lower half only (N/2 panels)."""
    P = []
    m = N // 2 if half else N
    sgn = -1.0 if fluid_outside else 1.0          # clockwise if the fluid is outside
    t0 = 0.0 if fluid_outside else -PI            # lower half: 0 -> -pi (cw) or -pi -> 0 (ccw)
    if not half:
        t0 = 0.0
    for i in range(m):
        t1 = t0 + sgn * 2 * PI * i / N
        t2 = t0 + sgn * 2 * PI * (i + 1) / N
        P.append((xc + R * math.cos(t1), yc + R * math.sin(t1), xc + R * math.cos(t2), yc + R * math.sin(t2)))
    return P


def _F(a, eta):
    """antiderivative of ln sqrt(a^2 + eta^2) in a"""
    if eta == 0.0:
        return a * math.log(abs(a)) - a if a != 0.0 else 0.0
    return 0.5 * a * math.log(a * a + eta * eta) - a + eta * math.atan(a / eta)


def bem_added_mass(outer, body, R, U=1.0, mirror_y=None):
    """Constant-panel BEM.  Boundary integral equation (G = -ln r / 2pi):
        1/2 phi_i + sum_j phi_j int_j dG/dnu_y ds = sum_j q_j int_j G ds ,
    q = dphi/dnu = 0 on walls, = U nu_x on the body.  If mirror_y is given,
    the panels are the half y <= mirror_y and each panel also acts through its
    mirror image (phi even in y - mirror_y for x-translation)."""
    P = outer + body
    nb0, n = len(outer), len(outer) + len(body)

    def geom(p):
        x1, y1, x2, y2 = p
        l = math.hypot(x2 - x1, y2 - y1)
        tx, ty = (x2 - x1) / l, (y2 - y1) / l
        return (x1, y1, l, tx, ty, ty, -tx)
    geo = [geom(p) for p in P]
    sources = [[g] for g in geo]
    if mirror_y is not None:
        for j, (x1, y1, x2, y2) in enumerate(P):   # reflected panel, reversed orientation
            sources[j].append(geom((x2, 2 * mirror_y - y2, x1, 2 * mirror_y - y1)))
    q = [0.0] * n
    for j in range(nb0, n):
        q[j] = U * geo[j][5]
    mids = [(0.5 * (p[0] + p[2]), 0.5 * (p[1] + p[3])) for p in P]
    inv2pi = 1.0 / (2 * PI)
    A, b = [], []
    for i in range(n):
        xi, yi = mids[i]
        row = [0.0] * (n + 1)
        rhs = 0.0
        for j in range(n):
            d = 0.0
            s = 0.0
            for m, (x1, y1, l, tx, ty, nx, ny) in enumerate(sources[j]):
                dx, dy = xi - x1, yi - y1
                xl = dx * tx + dy * ty
                eta = dx * nx + dy * ny
                if i == j and m == 0:
                    d += 0.5                      # jump term; principal value of own panel = 0
                    eta = 0.0
                elif abs(eta) > 1e-13 * l:
                    d += inv2pi * (math.atan((l - xl) / eta) + math.atan(xl / eta))
                if j >= nb0:
                    s += -inv2pi * (_F(l - xl, eta) - _F(-xl, eta))
            row[j] = d
            rhs += s * q[j]
        row[n] = 1.0                              # Lagrange multiplier column
        A.append(row)
        b.append(rhs)
    A.append([g[2] for g in geo] + [0.0])         # gauge: sum phi_j l_j = 0
    b.append(0.0)
    x = _solve_real(A, b)
    s = sum(x[j] * geo[j][5] * geo[j][2] for j in range(nb0, n))
    if mirror_y is not None:
        s *= 2.0
    return s / (U * PI * R * R), n


def bem_tank(R, Lx, Ly, xc, yc, N, wall_factor, sym=True):
    """C_a by BEM with N panels on the full circle (N a multiple of 16); wall
    panel length ~ wall_factor * (circle panel length), refined exactly in
    step with N."""
    assert N % 16 == 0
    h16 = wall_factor * 2 * PI * R / 16
    half = sym and abs(yc - 0.5 * Ly) < 1e-12
    outer = tank_panels(Lx, Ly, h16, half, mult=N // 16)
    body = circle_panels(xc, yc, R, N, fluid_outside=True, half=half)
    return bem_added_mass(outer, body, R, mirror_y=(0.5 * Ly if half else None))


def richardson(vals):
    """vals for N, 2N, 4N, ... -> rows (N, C, observed order, R1 (h^2 removed), R2 (h^4 removed))"""
    r1 = [None] + [vals[i] + (vals[i] - vals[i - 1]) / 3.0 for i in range(1, len(vals))]
    r2 = [None, None] + [r1[i] + (r1[i] - r1[i - 1]) / 15.0 for i in range(2, len(vals))]
    p = [None, None]
    for i in range(2, len(vals)):
        d1, d2 = vals[i - 1] - vals[i - 2], vals[i] - vals[i - 1]
        p.append(math.log2(d1 / d2) if d1 * d2 > 0 else float('nan'))
    return r1, r2, p


def convergence(label, fn, Ns):
    print(f"  {label}")
    print(f"    {'N_circle':>8} {'unknowns':>8} {'C_a (raw)':>14} {'order':>6} "
          f"{'Richardson h^2':>15} {'Richardson h^4':>15} {'time/s':>7}")
    vals, ns, ts = [], [], []
    for N in Ns:
        t = time.time()
        Ca, n = fn(N)
        ts.append(time.time() - t)
        vals.append(Ca)
        ns.append(n)
    r1, r2, p = richardson(vals)
    f = lambda v, w=15: (f"{v:{w}.9f}" if v is not None else " " * w)
    for i, N in enumerate(Ns):
        ps = f"{p[i]:6.2f}" if p[i] is not None else " " * 6
        print(f"    {N:8d} {ns[i]:8d} {vals[i]:14.9f} {ps} {f(r1[i])} {f(r2[i])} {ts[i]:7.2f}")
    best = r2[-1] if r2[-1] is not None else r1[-1]
    err = abs(r2[-1] - r1[-1]) if r2[-1] is not None else abs(r1[-1] - vals[-1])
    if len(vals) >= 4:
        err = max(err, abs(r2[-1] - r2[-2]))
    return best, err


# ============================================================================
#  main
# ============================================================================

CSV_CASES = [(1.0, 16.0, 8.0, 8.0, 4.0), (0.5, 12.0, 20.0, 4.0, 10.0)]


def write_csv():
    """The reference table of data/: images, K = 12 (BEM agrees to 1e-7)."""
    print("# Potential-flow added-mass coefficient C_a = m_a / (rho pi R^2) of a circular")
    print("# cylinder translating along x in a closed rectangular tank [0,Lx] x [0,Ly].")
    print("# Computed by docs/added_mass_tank.py --csv (method of images, multipoles to K = 12;")
    print("# the script's boundary element method agrees to 1e-7).")
    print("radius,tank_x,tank_y,centre_x,centre_y,ca_potential")
    for R, Lx, Ly, xc, yc in CSV_CASES:
        ca = ImageSolution(R, Lx, Ly, xc, yc, K=12).Ca
        print(f"{R},{Lx},{Ly},{xc},{yc},{ca:.9f}")


def main():
    if "--csv" in sys.argv:
        write_csv()
        return
    quick = "--quick" in sys.argv
    t_start = time.time()
    levels = [32, 64, 128] if quick else [32, 64, 128, 256]
    levels_main = levels if quick else levels + [512]
    print("Potential-flow added mass of a circular cylinder in a closed rectangular tank")
    print("C_a = m_a / (rho pi R^2) for translation along x;  C_a = 1 in unbounded fluid\n")

    # ---------------------------------------------------------------- B first
    print("=" * 78)
    print("Method B (images, elliptic lattice sums, multipoles to order K)")
    print("=" * 78)
    cases = [("1  R=1,   16 x 8,  centre (8, 4)", 1.0, 16.0, 8.0, 8.0, 4.0),
             ("2a R=1,   16 x 8,  centre (8.25, 4)", 1.0, 16.0, 8.0, 8.25, 4.0),
             ("2b R=1,   16 x 8,  centre (8.5, 4)", 1.0, 16.0, 8.0, 8.5, 4.0),
             ("3  R=0.5, 12 x 20, centre (4, 10)", 0.5, 12.0, 20.0, 4.0, 10.0)]
    Bval = {}
    print("  K-convergence (K = highest multipole order kept on the cylinder):")
    Ks = [1, 2, 3, 4, 6, 8, 12]
    print("    " + f"{'case':38s}" + "".join(f"{'K=' + str(K):>14s}" for K in Ks))
    for name, R, Lx, Ly, xc, yc in cases:
        row = [ImageSolution(R, Lx, Ly, xc, yc, K=K).Ca for K in Ks]
        Bval[name] = row[-1]
        print("    " + f"{name:38s}" + "".join(f"{v:14.10f}" for v in row))
    print("\n  leading orders (dipole only): with gamma = -R^2 Re G, G the image-velocity")
    print("  coefficient of the four dipole families, C_a(K=1) = (1+gamma)/(1-gamma) = 1 + 2 gamma + ...")
    for name, R, Lx, Ly, xc, yc in cases:
        lat = Lattice(Lx, Ly)
        z0 = complex(xc, yc)
        G = lat.Ereg0(2) - lat.E(2, 2 * z0) + lat.E(2, 2j * yc) - lat.E(2, complex(2 * xc))
        g = -R * R * G.real
        print(f"    {name:38s} gamma = {g:.8f}   1+2gamma = {1 + 2 * g:.8f}   "
              f"(1+g)/(1-g) = {(1 + g) / (1 - g):.8f}")
    # independent closed form for a centred cylinder: G = 2 e3 (Weierstrass), theta series
    def gamma_theta(R, Lx, Ly):
        q = math.exp(-PI * Ly / Lx)
        t3 = 1 + 2 * sum(q ** (n * n) for n in range(1, 40))
        t2 = 2 * sum(q ** ((n + 0.5) ** 2) for n in range(0, 40))
        return 2.0 / 3.0 * (PI * R / (2 * Lx)) ** 2 * (t2 ** 4 + t3 ** 4)
    g_th = gamma_theta(1.0, 16.0, 8.0)
    print("  centred cylinder: gamma = -2 R^2 e3 = (2/3)(pi R/2Lx)^2 (theta2^4 + theta3^4)(q = e^{-pi Ly/Lx})")
    print(f"    case 1 theta-series gamma = {g_th:.8f}   (1+g)/(1-g) = {(1 + g_th) / (1 - g_th):.8f}")
    print("\n  boundary-condition residuals of the K=12 image solution (max |u.n - U n_x|/U):")
    for name, R, Lx, Ly, xc, yc in cases[:1] + cases[3:]:
        sol = ImageSolution(R, Lx, Ly, xc, yc, K=12)
        rw, rb = sol.bc_residual(24)
        print(f"    {name:38s} walls {rw:.1e}   cylinder {rb:.1e}")

    # ---------------------------------------------------------------- A
    print("\n" + "=" * 78)
    print("Method A (BEM, constant panels, exact panel integrals)")
    print("=" * 78)
    print("  code check: cylinder a=1 concentric in a fixed cylinder b=2; classical exact result")
    print("  C_a = (b^2+a^2)/(b^2-a^2) = 5/3 (Greenhill, Encycl. Brit. 11th ed., 'Hydromechanics'; Lamb)")

    def annulus(N):
        outer = circle_panels(0.0, 0.0, 2.0, 2 * N, fluid_outside=False, half=True)
        body = circle_panels(0.0, 0.0, 1.0, N, fluid_outside=True, half=True)
        return bem_added_mass(outer, body, 1.0, mirror_y=0.0)
    v, e = convergence("annulus", annulus, levels)
    print(f"    -> {v:.9f}  (exact {5 / 3:.9f}, error {v - 5 / 3:+.1e})")
    print("\n  code check: mirror-symmetric solver vs full (no symmetry) solver, case 1:")
    for N in (32, 64):
        a_sym = bem_tank(1.0, 16.0, 8.0, 8.0, 4.0, N, 4.0, sym=True)[0]
        a_full = bem_tank(1.0, 16.0, 8.0, 8.0, 4.0, N, 4.0, sym=False)[0]
        print(f"    N={N:4d}  symmetric {a_sym:.12f}   full {a_full:.12f}   diff {a_sym - a_full:+.1e}")
    print("\n  wall panel length = 4 x circle panel length (8 x for case 3); N = panels on the circle")
    Aval = {}
    for name, R, Lx, Ly, xc, yc in cases:
        wf = 8.0 if R < 1.0 else 4.0
        Ns = levels_main if name.startswith("1 ") else levels
        Aval[name] = convergence(name, lambda N: bem_tank(R, Lx, Ly, xc, yc, N, wf), Ns)

    # ---------------------------------------------------------------- checks
    print("\n" + "=" * 78)
    print("Checks")
    print("=" * 78)
    print("  (i) R = 1 in a large square box L x L, centred: C_a -> 1, C_a - 1 ~ (R/L)^2")
    lem2 = (math.gamma(0.25) ** 2 / (2 * math.sqrt(2 * PI))) ** 2
    print(f"    leading order: C_a = 1 + varpi^2 (R/L)^2, varpi = lemniscate constant, varpi^2 = {lem2:.6f}")
    print(f"    {'L':>6} {'C_a (images)':>16} {'(C_a-1) L^2':>14} {'C_a (BEM, extrap.)':>20}")
    for Lb in (16.0, 64.0, 256.0, 1024.0):
        cb = ImageSolution(1.0, Lb, Lb, Lb / 2, Lb / 2, K=8).Ca
        sa = ""
        if Lb == 64.0:
            vals = [bem_tank(1.0, Lb, Lb, Lb / 2, Lb / 2, N, 16.0)[0] for N in levels]
            r1, r2, _ = richardson(vals)
            sa = f"{r2[-1]:20.9f}"
        print(f"    {Lb:6.0f} {cb:16.10f} {(cb - 1) * Lb * Lb:14.6f} {sa}")
    print("\n  (ii) cylinder centred between two infinite walls H apart (channel), R = 1")
    print("       images (independent zeta-value code) vs dipole formula (1+b)/(1-b), b = (pi^2/3)(R/H)^2,")
    print("       and the leading term 1 + (2 pi^2/3)(R/H)^2")
    print("       next order: b' = b + (pi^8/675)(R/H)^8 (octupole reflection), C_a = (1+b')/(1-b') + O((R/H)^12)")
    print(f"    {'H':>6} {'C_a images K=24':>16} {'(1+b)/(1-b)':>14} {'(1+b`)/(1-b`)':>14} {'1+2b':>12} "
          f"{'box 4H x H (lattice code)':>26}")
    for H in (8.0, 4.0, 3.0, 2.5):
        cc = channel_images(1.0, H, K=24)
        b_ = PI ** 2 / 3 * (1.0 / H) ** 2
        cl = ImageSolution(1.0, 4 * H, H, 2 * H, H / 2, K=24).Ca
        b2 = b_ + PI ** 8 / 675 * (1.0 / H) ** 8
        print(f"    {H:6.2f} {cc:16.10f} {(1 + b_) / (1 - b_):14.10f} {(1 + b2) / (1 - b2):14.10f} "
              f"{1 + 2 * b_:12.8f} {cl:26.10f}")
    print("    BEM for the H = 8 channel, as a 32 x 8 closed box (end walls 2H away):")
    v, e = convergence("box 32 x 8, centre (16, 4)",
                       lambda N: bem_tank(1.0, 32.0, 8.0, 16.0, 4.0, N, 8.0), levels)
    print(f"    -> BEM {v:.9f} +- {e:.1e}   images (channel) {channel_images(1.0, 8.0):.9f}")

    # ---------------------------------------------------------------- summary
    print("\n" + "=" * 78)
    print("Summary: C_a = m_a / (rho pi R^2)")
    print("=" * 78)
    print(f"  {'case':38s} {'A: BEM (extrap.)':>22} {'B: images K=12':>16} {'A - B':>9}")
    for name, *_ in cases:
        a, e = Aval[name]
        print(f"  {name:38s} {a:12.7f} +- {e:.0e} {Bval[name]:16.10f} {a - Bval[name]:+9.1e}")
    c1, c2a, c2b = (Bval[cases[i][0]] for i in range(3))
    print(f"\n  variation over the stroke x_c = 8 .. 8.5: {c2b - c1:+.2e} "
          f"(relative {(c2b - c1) / c1:+.1e});  x_c = 8.25: {c2a - c1:+.2e}")
    print(f"  m_a for R = 1: {c1 * PI:.6f} rho  (per unit length);  added-mass force -m_a dU/dt")
    print(f"\n  total run time {time.time() - t_start:.1f} s")


if __name__ == "__main__":
    main()
