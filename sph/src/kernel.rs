//! Smoothing kernels W(r, h) in 2D, support radius 2h.
//!
//! Each kernel also gives F(r) = (dW/dr)/r, so that ∇_i W_ij = F(r_ij) r_ij
//! with r_ij = r_i − r_j; F is finite at r = 0.

use protocol::config::KernelChoice;
use std::f64::consts::PI;

/// A radial smoothing kernel with compact support.
pub trait Kernel: Copy + Send + Sync {
    /// Smoothing length h.
    fn h(&self) -> f64;
    /// Support radius (2h for both kernels here).
    fn support(&self) -> f64 {
        2.0 * self.h()
    }
    /// W(r).
    fn w(&self, r: f64) -> f64;
    /// F(r) = (dW/dr)/r, so that ∇_i W_ij = F r_ij.
    fn grad_factor(&self, r: f64) -> f64;
}

/// Cubic spline, thesis eq. 4.0.11, α_D = 10/(7πh²).
#[derive(Debug, Clone, Copy)]
pub struct CubicSpline {
    h: f64,
    /// 1/h: q = r/h as a product, not a division per pair.
    inv_h: f64,
    alpha: f64,
    /// α/h², the scale of F.
    grad_scale: f64,
}

impl CubicSpline {
    /// Cubic spline of smoothing length h.
    pub fn new(h: f64) -> Self {
        let alpha = 10.0 / (7.0 * PI * h * h);
        Self {
            h,
            inv_h: 1.0 / h,
            alpha,
            grad_scale: alpha / (h * h),
        }
    }
}

impl Kernel for CubicSpline {
    #[inline(always)]
    fn h(&self) -> f64 {
        self.h
    }
    // Both pieces are evaluated and one is selected: the choice depends on
    // the distance, which a branch predictor cannot guess.
    #[inline(always)]
    fn w(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        let t = 2.0 - q;
        let inner = self.alpha * (1.0 - 1.5 * q * q + 0.75 * q * q * q);
        let outer = self.alpha * 0.25 * t * t * t;
        let w = if q < 1.0 { inner } else { outer };
        if q < 2.0 { w } else { 0.0 }
    }
    #[inline(always)]
    fn grad_factor(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        let c = self.grad_scale;
        let t = 2.0 - q;
        // dW/dr = α/h (−3q + 9/4 q²), divided by r = q h.
        let inner = c * (-3.0 + 2.25 * q);
        let outer = -0.75 * c * t * t / q;
        let f = if q < 1.0 { inner } else { outer };
        if q < 2.0 { f } else { 0.0 }
    }
}

/// Wendland C2 in 2D: W = α (1 − q/2)⁴ (2q + 1), α = 7/(4πh²).
#[derive(Debug, Clone, Copy)]
pub struct WendlandC2 {
    h: f64,
    /// 1/h: q = r/h as a product, not a division per pair.
    inv_h: f64,
    alpha: f64,
    /// −5α/h², the scale of F.
    grad_scale: f64,
}

impl WendlandC2 {
    /// Wendland C2 of smoothing length h.
    pub fn new(h: f64) -> Self {
        let alpha = 7.0 / (4.0 * PI * h * h);
        Self {
            h,
            inv_h: 1.0 / h,
            alpha,
            grad_scale: -5.0 * alpha / (h * h),
        }
    }
}

impl Kernel for WendlandC2 {
    #[inline(always)]
    fn h(&self) -> f64 {
        self.h
    }
    #[inline(always)]
    fn w(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        if q < 2.0 {
            let t = 1.0 - 0.5 * q;
            self.alpha * t * t * t * t * (2.0 * q + 1.0)
        } else {
            0.0
        }
    }
    #[inline(always)]
    fn grad_factor(&self, r: f64) -> f64 {
        let q = r * self.inv_h;
        if q < 2.0 {
            // dW/dr = −5 α q (1 − q/2)³ / h, divided by r = q h.
            let t = 1.0 - 0.5 * q;
            self.grad_scale * t * t * t
        } else {
            0.0
        }
    }
}

/// The kernel a scene chose; stages dispatch once on it and run generic code.
#[derive(Debug, Clone, Copy)]
pub enum AnyKernel {
    CubicSpline(CubicSpline),
    WendlandC2(WendlandC2),
}

impl AnyKernel {
    /// The configured kernel at smoothing length h.
    pub fn new(choice: KernelChoice, h: f64) -> Self {
        match choice {
            KernelChoice::CubicSpline => AnyKernel::CubicSpline(CubicSpline::new(h)),
            KernelChoice::WendlandC2 => AnyKernel::WendlandC2(WendlandC2::new(h)),
        }
    }

    /// Support radius.
    pub fn support(&self) -> f64 {
        match self {
            AnyKernel::CubicSpline(k) => k.support(),
            AnyKernel::WendlandC2(k) => k.support(),
        }
    }

    /// Smoothing length.
    pub fn h(&self) -> f64 {
        match self {
            AnyKernel::CubicSpline(k) => k.h(),
            AnyKernel::WendlandC2(k) => k.h(),
        }
    }
}

/// Runs a generic expression with the concrete kernel inside an [`AnyKernel`].
#[macro_export]
macro_rules! with_kernel {
    ($any:expr, |$k:ident| $body:expr) => {
        match $any {
            $crate::kernel::AnyKernel::CubicSpline($k) => $body,
            $crate::kernel::AnyKernel::WendlandC2($k) => $body,
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ W dA over the plane by a fine polar quadrature.
    fn integral<K: Kernel>(k: &K) -> f64 {
        let n = 20_000;
        let dr = k.support() / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                2.0 * PI * r * k.w(r) * dr
            })
            .sum()
    }

    fn check_gradient<K: Kernel>(k: &K) {
        for i in 1..200 {
            let r = i as f64 * k.support() / 200.0;
            let e = 1e-7 * k.h();
            let fd = (k.w(r + e) - k.w(r - e)) / (2.0 * e);
            let an = k.grad_factor(r) * r;
            assert!(
                (fd - an).abs() < 1e-6 * k.w(0.0) / k.h(),
                "r={r} fd={fd} an={an}"
            );
        }
    }

    #[test]
    fn kernels_are_normalised_to_one() {
        for h in [0.013, 1.0] {
            assert!((integral(&CubicSpline::new(h)) - 1.0).abs() < 1e-6);
            assert!((integral(&WendlandC2::new(h)) - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn kernel_gradient_matches_derivative_of_w() {
        check_gradient(&CubicSpline::new(0.7));
        check_gradient(&WendlandC2::new(0.7));
    }

    #[test]
    fn kernel_gradient_is_antisymmetric_and_vanishes_outside_support() {
        let k = CubicSpline::new(0.5);
        let (rx, ry): (f64, f64) = (0.3, -0.4);
        let r = (rx * rx + ry * ry).sqrt();
        let gij = [k.grad_factor(r) * rx, k.grad_factor(r) * ry];
        let gji = [k.grad_factor(r) * -rx, k.grad_factor(r) * -ry];
        assert_eq!(gij[0], -gji[0]);
        assert_eq!(gij[1], -gji[1]);
        assert_eq!(k.w(1.0), 0.0);
        assert_eq!(k.grad_factor(1.0), 0.0);
        assert!(k.grad_factor(0.0).is_finite() && k.grad_factor(0.0) < 0.0);
    }
}
