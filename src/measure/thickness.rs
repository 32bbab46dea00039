//! Radial ice thickness and ice load from the iced and bare diameters.
//!
//! t = (D − d)/2; w = ρ·π·t·(d + t) (ASCE 7 ice load per unit length; ρ = 900 kg/m³ glaze);
//! the equivalent uniform radial thickness of a mass per metre m is t_eq = √(m/(πρ) + R²) − R.

/// Radial ice thickness t = (D − d)/2 (mm) from the iced D and bare d diameters (mm).
pub fn radial_thickness_mm(iced_mm: f64, bare_mm: f64) -> f64 {
    (iced_mm - bare_mm) / 2.0
}

/// Ice load per metre w = ρ·π·t·(d + t) (kg/m); 0 for t ≤ 0.
pub fn ice_load_kg_per_m(thickness_mm: f64, bare_mm: f64, density_kg_m3: f64) -> f64 {
    if thickness_mm.is_nan() || thickness_mm <= 0.0 {
        return 0.0;
    }
    let (t, d) = (thickness_mm / 1000.0, bare_mm / 1000.0);
    density_kg_m3 * std::f64::consts::PI * t * (d + t)
}

/// Equivalent uniform radial thickness (mm) of an ice mass per metre `m` (kg/m) on a bare
/// conductor of diameter `bare_mm`.
pub fn equivalent_thickness_mm(mass_kg_per_m: f64, bare_mm: f64, density_kg_m3: f64) -> f64 {
    let r = bare_mm / 2000.0;
    ((mass_kg_per_m / (std::f64::consts::PI * density_kg_m3) + r * r).sqrt() - r) * 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_and_equivalent_thickness_are_inverse() {
        // 12.7 mm radial glaze on a 28.1 mm ACSR Drake: w = 900·π·0.0127·(0.0281+0.0127) = 1.465 kg/m.
        let w = ice_load_kg_per_m(12.7, 28.1, 900.0);
        assert!((w - 1.4653).abs() < 1e-3, "{w}");
        assert!((equivalent_thickness_mm(w, 28.1, 900.0) - 12.7).abs() < 1e-9);
        assert_eq!(radial_thickness_mm(82.0, 28.0), 27.0);
        assert_eq!(ice_load_kg_per_m(-0.2, 28.1, 900.0), 0.0);
    }
}
