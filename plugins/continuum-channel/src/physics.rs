//! Pointwise physics of the channel: turbulent friction (Eqs 3/5), Darcy–Weisbach bed
//! shear stress, the Shields number and Meyer-Peter–Müller bedload (Eq 2), and the
//! channel width of a cross-section of area S.
//!
//! Everything is SI: m, s, kg, Pa. Discharges are m³/s, areas m², sediment fluxes are
//! m³/s of solid grains (bulk volume is that divided by 1 − Φ).

use serde::{Deserialize, Serialize};

/// Shape of the channel cross-section, which sets the width W(S) in Eq 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum CrossSection {
    /// Triangular notch in the bed with flanks at the angle of repose θ under a flat ice
    /// roof: S = W² tanθ / 4, so W = 2 √(S / tanθ). This is the geometry behind the
    /// paper's Eq 16 (S_max = W_max² tanθ / 4, Fig 8), so the default.
    #[default]
    Triangular,
    /// Semicircle of diameter W under a flat roof: S = π W² / 8, W = √(8 S / π).
    Semicircle,
}

impl CrossSection {
    /// Coefficient c_W of W = c_W √S (m⁰: W in m when S in m²) for repose angle θ (rad).
    pub fn width_coefficient(self, repose_angle: f64) -> f64 {
        match self {
            CrossSection::Triangular => 2.0 / repose_angle.tan().sqrt(),
            CrossSection::Semicircle => (8.0 / std::f64::consts::PI).sqrt(),
        }
    }
}

/// Turbulent friction coefficient F = ρ_w g n'² [2(π+2)²/π]^(2/3) of Eqs 3 and 5, in
/// kg m^(-8/3) (= Pa s² m^(-5/3)), so that F Q²/S^(8/3) is a pressure gradient in Pa/m
/// for Q in m³/s and S in m².
///
/// The paper prints `n'` to the first power; only `n'²` makes F Q²/S^(8/3) a pressure
/// gradient (Manning: u = R^(2/3) √(slope)/n', so the friction slope goes with n'²).
///
/// * `rho_water`: ρ_w, kg/m³; `gravity`: g, m/s²; `manning`: n', s m^(-1/3).
pub fn friction_coefficient(rho_water: f64, gravity: f64, manning: f64) -> f64 {
    let pi = std::f64::consts::PI;
    rho_water * gravity * manning * manning * (2.0 * (pi + 2.0).powi(2) / pi).powf(2.0 / 3.0)
}

/// Cube root of x > 0 (finite, normal): a bit-level first guess (~3 % off) refined by three
/// Halley steps (cubic convergence) to about one ulp; several times cheaper than libm's.
#[inline]
pub fn cbrt_positive(x: f64) -> f64 {
    let mut y = f64::from_bits(x.to_bits() / 3 + 0x2A9F_7893_782D_A1CE);
    for _ in 0..3 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    y
}

/// S^(8/3) for S > 0.
#[inline]
pub fn area_pow_8_3(s: f64) -> f64 {
    let c = if s.is_normal() { cbrt_positive(s) } else { s.cbrt() };
    let c2 = c * c;
    s * s * c2
}

/// Bedload transport law (Eq 2) with Darcy–Weisbach shear stress, pre-multiplied for the
/// inner loops.
///
/// τ = f' ρ_w (Q/S)²/8 (Pa), τ* = τ / ((ρ_s − ρ_w) g D) (Shields number),
/// Q_s = 8 max(0, τ* − τ*_c)^(3/2) W √((ρ_s − ρ_w)/ρ_w g D³) (m³/s of solids), W = c_W √S.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bedload {
    /// c_τ in τ* = c_τ (Q/S)²: f' ρ_w / (8 (ρ_s − ρ_w) g D), s²/m².
    pub shields_coefficient: f64,
    /// τ*_c, dimensionless.
    pub critical_shields: f64,
    /// K in Q_s = K max(0, τ* − τ*_c)^(3/2) √S: 8 c_W √(R g D³) with R = (ρ_s − ρ_w)/ρ_w,
    /// m²/s (Q_s in m³/s for S in m²).
    pub flux_coefficient: f64,
    /// f' ρ_w / 8, kg/m³ (τ = this × (Q/S)²).
    pub stress_coefficient: f64,
}

impl Bedload {
    /// The law for friction factor `darcy_weisbach` (f'), densities (kg/m³), gravity (m/s²),
    /// grain diameter `diameter` (m), critical Shields number and width coefficient c_W.
    pub fn new(
        darcy_weisbach: f64,
        rho_water: f64,
        rho_sediment: f64,
        gravity: f64,
        diameter: f64,
        critical_shields: f64,
        width_coefficient: f64,
    ) -> Self {
        let submerged = (rho_sediment - rho_water) * gravity * diameter;
        let r = (rho_sediment - rho_water) / rho_water;
        Self {
            shields_coefficient: darcy_weisbach * rho_water / (8.0 * submerged),
            critical_shields,
            flux_coefficient: 8.0 * width_coefficient * (r * gravity * diameter.powi(3)).sqrt(),
            stress_coefficient: darcy_weisbach * rho_water / 8.0,
        }
    }

    /// Darcy–Weisbach bed shear stress τ = f' ρ_w (Q/S)²/8, Pa.
    #[inline]
    pub fn shear_stress(&self, discharge: f64, area: f64) -> f64 {
        let u = discharge / area;
        self.stress_coefficient * u * u
    }

    /// Shields number τ* (dimensionless) for discharge Q (m³/s) and area S (m²).
    #[inline]
    pub fn shields_number(&self, discharge: f64, area: f64) -> f64 {
        let u = discharge / area;
        self.shields_coefficient * u * u
    }

    /// Bedload flux magnitude Q_s (m³/s of solids), Eq 2, for |Q| (m³/s) and S (m²).
    #[inline]
    pub fn flux(&self, discharge: f64, area: f64) -> f64 {
        let excess = self.shields_number(discharge, area) - self.critical_shields;
        if excess <= 0.0 {
            return 0.0;
        }
        self.flux_coefficient * excess * excess.sqrt() * area.sqrt()
    }

    /// Q_s and ∂Q_s/∂S (m³/s and m/s) at fixed Q. ∂Q_s/∂S ≤ 0 always: a wider channel at
    /// the same discharge is slower, and the fall in τ* outweighs the gain in width.
    #[inline]
    pub fn flux_and_slope(&self, discharge: f64, area: f64) -> (f64, f64) {
        let q2c = self.shields_coefficient * discharge * discharge;
        let inv_s2 = 1.0 / (area * area);
        let tau = q2c * inv_s2;
        let excess = tau - self.critical_shields;
        if excess <= 0.0 {
            return (0.0, 0.0);
        }
        let se = excess.sqrt();
        let ss = area.sqrt();
        let qs = self.flux_coefficient * excess * se * ss;
        // d/dS [K e^(3/2) S^(1/2)] with de/dS = −2τ*/S:
        let d = self.flux_coefficient * se / ss * (-3.0 * tau + 0.5 * excess);
        (qs, d)
    }

    /// Area at which τ* = τ*_c for discharge |Q| (m²): no transport for S at or above it.
    /// Infinite when τ*_c = 0 and Q ≠ 0.
    #[inline]
    pub fn threshold_area(&self, discharge: f64) -> f64 {
        if self.critical_shields <= 0.0 {
            if discharge == 0.0 {
                return 0.0;
            }
            return f64::INFINITY;
        }
        discharge.abs() * (self.shields_coefficient / self.critical_shields).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law() -> Bedload {
        Bedload::new(0.1, 1000.0, 2600.0, 9.81, 1e-3, 0.047, CrossSection::Triangular.width_coefficient(0.5))
    }

    #[test]
    fn friction_coefficient_matches_hand_value() {
        // 2(π+2)²/π = 16.829..., ^(2/3) = 6.5676...
        let f = friction_coefficient(1000.0, 9.81, 0.1);
        let expect = 1000.0 * 9.81 * 0.01 * (2.0 * (std::f64::consts::PI + 2.0).powi(2) / std::f64::consts::PI).powf(2.0 / 3.0);
        assert!((f - expect).abs() < 1e-9);
        assert!((f - 644.28).abs() < 0.5, "F = {f}");
    }

    #[test]
    fn fast_cube_root_is_accurate() {
        let mut x = 1e-300f64;
        while x < 1e300 {
            for m in [1.0, 1.37, 2.9, 7.77] {
                let v = x * m;
                let r = cbrt_positive(v);
                assert!((r / v.cbrt() - 1.0).abs() < 4e-16, "cbrt({v}) = {r} vs {}", v.cbrt());
            }
            x *= 1e7;
        }
    }

    #[test]
    fn area_power_is_exact() {
        for s in [1e-4, 0.01, 0.3, 1.0, 7.5, 1e3] {
            let p = area_pow_8_3(s);
            assert!((p / s.powf(8.0 / 3.0) - 1.0).abs() < 1e-14, "S = {s}");
        }
    }

    #[test]
    fn bedload_matches_eq2_directly() {
        let l = law();
        let (q, s) = (0.8, 0.3);
        let tau = 0.125 * 0.1 * 1000.0 * (q / s) * (q / s);
        let shields = tau / (1600.0 * 9.81 * 1e-3);
        let w = 2.0 * (s / 0.5f64.tan()).sqrt();
        let expect = 8.0 * (shields - 0.047).powf(1.5) * w * (1.6 * 9.81 * 1e-9f64).sqrt();
        assert!((l.flux(q, s) / expect - 1.0).abs() < 1e-12);
        assert!((l.shear_stress(q, s) - tau).abs() < 1e-12);
    }

    #[test]
    fn slope_matches_finite_difference_and_is_negative() {
        let l = law();
        for &(q, s) in &[(0.8, 0.3), (0.05, 0.01), (2.0, 1.5)] {
            let (qs, d) = l.flux_and_slope(q, s);
            let h = 1e-6 * s;
            let fd = (l.flux(q, s + h) - l.flux(q, s - h)) / (2.0 * h);
            assert!(qs > 0.0);
            assert!(d < 0.0);
            assert!((d / fd - 1.0).abs() < 1e-6, "{d} vs {fd}");
        }
    }

    #[test]
    fn no_transport_at_or_beyond_threshold_area() {
        let l = law();
        let q = 0.5;
        let sc = l.threshold_area(q);
        assert!((l.shields_number(q, sc) - 0.047).abs() < 1e-12);
        assert_eq!(l.flux(q, sc * 1.0001), 0.0);
        assert!(l.flux(q, sc * 0.999) > 0.0);
        assert_eq!(l.flux(0.0, 0.01), 0.0);
    }
}
