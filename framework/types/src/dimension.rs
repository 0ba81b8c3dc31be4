//! Physical dimensions as exponents of (m, kg, s, A, rad).

/// Physical dimension of a quantity as exponents of (m, kg, s, A, rad), 4-bit signed each.
///
/// Angles are kept as their own base dimension (although SI calls the radian
/// dimensionless) so that `"45 mm"` given for an angle is caught. `#[repr(transparent)]`:
/// it crosses the C ABI as its `u32`.
#[repr(transparent)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Dimension(pub u32);

impl Dimension {
    /// Builds a dimension from exponents of m, kg, s, A, rad (each in -8..=7).
    pub const fn new(m: i8, kg: i8, s: i8, a: i8, rad: i8) -> Self {
        const fn nib(x: i8, shift: u32) -> u32 {
            ((x as u32) & 0xF) << shift
        }
        Dimension(nib(m, 0) | nib(kg, 4) | nib(s, 8) | nib(a, 12) | nib(rad, 16))
    }
    /// The exponents (m, kg, s, A, rad).
    pub const fn exponents(self) -> [i8; 5] {
        const fn get(bits: u32, shift: u32) -> i8 {
            let v = ((bits >> shift) & 0xF) as i8;
            if v >= 8 {
                v - 16
            } else {
                v
            }
        }
        [
            get(self.0, 0),
            get(self.0, 4),
            get(self.0, 8),
            get(self.0, 12),
            get(self.0, 16),
        ]
    }
    /// `self · other`.
    pub const fn mul(self, other: Dimension) -> Dimension {
        self.combine(other, 1)
    }
    /// `self / other`.
    pub const fn div(self, other: Dimension) -> Dimension {
        self.combine(other, -1)
    }
    /// `self^p`.
    pub const fn powi(self, p: i8) -> Dimension {
        let x = self.exponents();
        Dimension::new(x[0] * p, x[1] * p, x[2] * p, x[3] * p, x[4] * p)
    }
    const fn combine(self, other: Dimension, sign: i8) -> Dimension {
        let (x, y) = (self.exponents(), other.exponents());
        Dimension::new(
            x[0] + sign * y[0],
            x[1] + sign * y[1],
            x[2] + sign * y[2],
            x[3] + sign * y[3],
            x[4] + sign * y[4],
        )
    }

    /// The dimension of a coherent SI unit expression, as a plugin declares it:
    /// symbols `m kg s A rad V N ohm` (or `Ω`) and `1`, joined by `*` or `/`, each with an
    /// optional integer power (`kg*m^2`, `N*m/A`, `1/s`, `s/rad`). Only coherent units:
    /// a declaration states what SI value the plugin receives, so `mm` is refused here
    /// (scenes may write `"5 mm"`; the host converts).
    pub fn of_si_unit(text: &str) -> Result<Dimension, String> {
        let mut dim = Dimension::NONE;
        let mut sign = 1i8;
        let text = text.replace('·', "*");
        let mut rest = text.trim();
        if rest.is_empty() {
            return Err("an empty unit (leave `unit` out for a pure number)".into());
        }
        loop {
            let end = rest.find(['*', '/']).unwrap_or(rest.len());
            let tok = rest[..end].trim();
            let (sym, power) = match tok.split_once('^') {
                Some((s, p)) => (
                    s.trim(),
                    p.trim()
                        .parse::<i8>()
                        .map_err(|_| format!("`{tok}`: the power must be an integer"))?,
                ),
                None => (tok, 1),
            };
            let d = match sym {
                "1" => Dimension::NONE,
                "m" => Dimension::LENGTH,
                "kg" => Dimension::MASS,
                "s" => Dimension::TIME,
                "A" => Dimension::CURRENT,
                "rad" => Dimension::ANGLE,
                "V" => Dimension::VOLTAGE,
                "N" => Dimension::FORCE,
                "ohm" | "Ω" => Dimension::RESISTANCE,
                _ => {
                    return Err(format!(
                        "`{sym}` is not a coherent SI unit symbol; use m, kg, s, A, rad, V, N, ohm \
                         (declarations are in SI; scenes may use any unit of the dimension)"
                    ))
                }
            };
            dim = dim.combine(d.powi(power), sign);
            if end == rest.len() {
                return Ok(dim);
            }
            sign = if rest[end..].starts_with('/') { -1 } else { 1 };
            rest = &rest[end + 1..];
        }
    }

    /// A pure number.
    pub const NONE: Dimension = Dimension::new(0, 0, 0, 0, 0);
    /// m
    pub const LENGTH: Dimension = Dimension::new(1, 0, 0, 0, 0);
    /// rad
    pub const ANGLE: Dimension = Dimension::new(0, 0, 0, 0, 1);
    /// s
    pub const TIME: Dimension = Dimension::new(0, 0, 1, 0, 0);
    /// m/s
    pub const LINEAR_SPEED: Dimension = Dimension::new(1, 0, -1, 0, 0);
    /// rad/s
    pub const ANGULAR_SPEED: Dimension = Dimension::new(0, 0, -1, 0, 1);
    /// 1/s
    pub const FREQUENCY: Dimension = Dimension::new(0, 0, -1, 0, 0);
    /// s/m: weight of a linear-velocity residual.
    pub const PER_LINEAR_SPEED: Dimension = Dimension::new(-1, 0, 1, 0, 0);
    /// s/rad: weight of an angular-velocity residual.
    pub const PER_ANGULAR_SPEED: Dimension = Dimension::new(0, 0, 1, 0, -1);
    /// kg
    pub const MASS: Dimension = Dimension::new(0, 1, 0, 0, 0);
    /// A
    pub const CURRENT: Dimension = Dimension::new(0, 0, 0, 1, 0);
    /// N = kg·m·s⁻²
    pub const FORCE: Dimension = Dimension::new(1, 1, -2, 0, 0);
    /// V = kg·m²·s⁻³·A⁻¹
    pub const VOLTAGE: Dimension = Dimension::new(2, 1, -3, -1, 0);
    /// Ω = kg·m²·s⁻³·A⁻²
    pub const RESISTANCE: Dimension = Dimension::new(2, 1, -3, -2, 0);
    /// N·m = kg·m²·s⁻²
    pub const TORQUE: Dimension = Dimension::new(2, 1, -2, 0, 0);
    /// N·m/A = kg·m²·s⁻²·A⁻¹
    pub const TORQUE_CONSTANT: Dimension = Dimension::new(2, 1, -2, -1, 0);
    /// kg·m²
    pub const INERTIA: Dimension = Dimension::new(2, 1, 0, 0, 0);

    /// The largest magnitude (SI) a quantity of this dimension may have anywhere in a
    /// scene, a parameter, a live change or an operator command, unless a plugin declares
    /// a tighter bound: past it a value is a mistake (a unit slip, a typo, a hostile
    /// input), and a finite 1e308 would otherwise reach the QP and overflow there. The
    /// figures are far beyond any robot Fulcrum drives: a kilometre, 10⁴ rad (1,600
    /// turns), 100 m/s, 10³ rad/s, 10⁹ s (31 years), 1 MHz, 10⁵ V, 10⁴ A, 10⁴ kg, 10⁶ N,
    /// 10⁶ N·m; any other dimension (a gain, a weight, a dimensionless number) 10¹².
    pub const fn physical_limit(self) -> f64 {
        match self {
            Self::LENGTH => 1e3,
            Self::ANGLE => 1e4,
            Self::LINEAR_SPEED => 1e2,
            Self::ANGULAR_SPEED => 1e3,
            Self::TIME => 1e9,
            Self::FREQUENCY => 1e6,
            Self::VOLTAGE => 1e5,
            Self::CURRENT => 1e4,
            Self::MASS => 1e4,
            Self::FORCE => 1e6,
            Self::TORQUE => 1e6,
            _ => 1e12,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Dimension;

    #[test]
    fn si_unit_expressions_read_as_their_dimension() {
        let d = |s: &str| Dimension::of_si_unit(s).unwrap();
        assert_eq!(d("m"), Dimension::LENGTH);
        assert_eq!(d("m/s"), Dimension::LINEAR_SPEED);
        assert_eq!(d("rad / s"), Dimension::ANGULAR_SPEED);
        assert_eq!(d("1/s"), Dimension::FREQUENCY);
        assert_eq!(d("s/rad"), Dimension::PER_ANGULAR_SPEED);
        assert_eq!(d("kg*m^2"), Dimension::INERTIA);
        assert_eq!(d("N*m/A"), Dimension::TORQUE_CONSTANT);
        assert_eq!(d("V"), Dimension::VOLTAGE);
        assert_eq!(d("ohm"), Dimension::RESISTANCE);
        assert_eq!(d("m/s^2"), Dimension::new(1, 0, -2, 0, 0));
        assert!(Dimension::of_si_unit("mm").unwrap_err().contains("`mm`"));
        assert!(Dimension::of_si_unit("").is_err());
        assert!(Dimension::of_si_unit("m^x").is_err());
    }
}
