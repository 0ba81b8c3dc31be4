//! Quantities with units in scene files: `"45 mm"`, `"80 deg"`, `"1 deg/s"`,
//! `"1000 s/mm"`, `"0.1*pi/180 s/rad"`, `"3.2e-6 kg*m^2"`. Everything is converted to SI
//! (m, kg, s, A, rad) and its dimension checked against what the key expects.
//!
//! Grammar: `NUMBER [UNIT]`, where `NUMBER` is a product/quotient of decimal numbers and
//! `pi` (e.g. `0.1*pi/180`), and `UNIT` is a product/quotient of unit symbols with optional
//! integer powers (`kg*m^2`, `N*m/A`, `s/mm`, `1/s`), read left to right (`a/b*c` is
//! `(a/b)·c`).

use fulcrum_plugin_api::Dimension;

/// A parsed quantity in SI with its dimension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantity {
    /// Value in SI units.
    pub value: f64,
    /// Its dimension.
    pub dimension: Dimension,
}

/// Why a quantity string could not be read.
#[derive(Clone, Debug, PartialEq)]
pub enum UnitError {
    /// The number part is not a number.
    BadNumber {
        /// The offending text.
        text: String,
    },
    /// A unit symbol is not known.
    UnknownUnit {
        /// The symbol.
        symbol: String,
    },
    /// Malformed unit expression.
    BadUnit {
        /// The offending text.
        text: String,
    },
}

impl std::fmt::Display for UnitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            UnitError::BadNumber { text } => write!(f, "`{text}` is not a number"),
            UnitError::UnknownUnit { symbol } => write!(
                f,
                "unknown unit `{symbol}` (known: m mm cm um nm km, rad mrad deg rev, s ms us ns min h, \
                 Hz kHz rpm, kg g, A mA, V mV, ohm, N)"
            ),
            UnitError::BadUnit { text } => write!(f, "cannot read the unit `{text}`"),
        }
    }
}

impl std::error::Error for UnitError {}

const PI: f64 = core::f64::consts::PI;

/// A unit symbol: (factor, power of ten, dimension). Powers of ten are kept apart from the
/// other factors so that decimal input stays decimal-exact: `"1e-4 mm"` is read as the
/// literal `1e-7`, the double nearest 10⁻⁷, not as `1e-4 × 1e-3` (one rounding off).
fn symbol(s: &str) -> Option<(f64, i32, Dimension)> {
    let d = Dimension::new;
    Some(match s {
        "m" => (1.0, 0, Dimension::LENGTH),
        "mm" => (1.0, -3, Dimension::LENGTH),
        "cm" => (1.0, -2, Dimension::LENGTH),
        "um" | "µm" | "μm" => (1.0, -6, Dimension::LENGTH),
        "nm" => (1.0, -9, Dimension::LENGTH),
        "km" => (1.0, 3, Dimension::LENGTH),
        "rad" => (1.0, 0, Dimension::ANGLE),
        "mrad" => (1.0, -3, Dimension::ANGLE),
        "urad" | "µrad" | "μrad" => (1.0, -6, Dimension::ANGLE),
        "deg" | "°" => (PI / 180.0, 0, Dimension::ANGLE),
        "rev" | "turn" => (2.0 * PI, 0, Dimension::ANGLE),
        "s" => (1.0, 0, Dimension::TIME),
        "ms" => (1.0, -3, Dimension::TIME),
        "us" | "µs" | "μs" => (1.0, -6, Dimension::TIME),
        "ns" => (1.0, -9, Dimension::TIME),
        "min" => (60.0, 0, Dimension::TIME),
        "h" => (3600.0, 0, Dimension::TIME),
        "Hz" => (1.0, 0, Dimension::FREQUENCY),
        "kHz" => (1.0, 3, Dimension::FREQUENCY),
        "rpm" => (2.0 * PI / 60.0, 0, Dimension::ANGULAR_SPEED),
        "kg" => (1.0, 0, Dimension::MASS),
        "g" => (1.0, -3, Dimension::MASS),
        "A" => (1.0, 0, Dimension::CURRENT),
        "mA" => (1.0, -3, Dimension::CURRENT),
        "V" => (1.0, 0, Dimension::VOLTAGE),
        "mV" => (1.0, -3, Dimension::VOLTAGE),
        "ohm" | "Ω" => (1.0, 0, Dimension::RESISTANCE),
        "N" => (1.0, 0, d(1, 1, -2, 0, 0)),
        "mN" => (1.0, -3, d(1, 1, -2, 0, 0)),
        _ => return None,
    })
}

/// Reads `0.1*pi/180`-style numbers.
pub fn parse_number_expr(text: &str) -> Result<f64, UnitError> {
    let bad = || UnitError::BadNumber {
        text: text.to_string(),
    };
    let mut value = 1.0;
    let mut op = '*';
    let mut rest = text.trim();
    if rest.is_empty() {
        return Err(bad());
    }
    loop {
        let end = rest.find(['*', '/']).unwrap_or(rest.len());
        let tok = rest[..end].trim();
        let v = match tok {
            "pi" | "π" => PI,
            "-pi" | "-π" => -PI,
            _ => tok.parse::<f64>().map_err(|_| bad())?,
        };
        if op == '*' {
            value *= v;
        } else {
            value /= v;
        }
        if end == rest.len() {
            break;
        }
        op = rest[end..].chars().next().unwrap_or('*');
        rest = &rest[end + 1..];
    }
    if value.is_finite() {
        Ok(value)
    } else {
        Err(bad())
    }
}

/// Reads a unit expression such as `mm/s`, `kg*m^2`, `s/rad`, `1/s`: (SI scale, dimension).
pub fn parse_unit(text: &str) -> Result<(f64, Dimension), UnitError> {
    let (factor, exp, dim) = parse_unit_parts(text)?;
    Ok((factor * 10f64.powi(exp), dim))
}

/// A unit expression as (factor, power of ten, dimension); see [`symbol`].
fn parse_unit_parts(text: &str) -> Result<(f64, i32, Dimension), UnitError> {
    let bad = || UnitError::BadUnit {
        text: text.to_string(),
    };
    let mut factor = 1.0;
    let mut exp = 0i32;
    let mut dim = Dimension::NONE;
    let mut sign = 1i8;
    let normalized = text.replace('·', "*");
    let mut rest = normalized.trim();
    if rest.is_empty() {
        return Err(bad());
    }
    loop {
        let end = rest.find(['*', '/']).unwrap_or(rest.len());
        let tok = rest[..end].trim();
        if tok.is_empty() {
            return Err(bad());
        }
        let (sym, power) = match tok.split_once('^') {
            Some((s, p)) => (s.trim(), p.trim().parse::<i8>().map_err(|_| bad())?),
            None => (tok, 1),
        };
        let (f, e, d) = if sym == "1" {
            (1.0, 0, Dimension::NONE)
        } else {
            symbol(sym).ok_or_else(|| UnitError::UnknownUnit {
                symbol: sym.to_string(),
            })?
        };
        let p = (sign * power) as i32;
        factor *= f.powi(p);
        exp += e * p;
        dim = if sign > 0 {
            dim.mul(d.powi(power))
        } else {
            dim.div(d.powi(power))
        };
        if end == rest.len() {
            break;
        }
        sign = if rest[end..].starts_with('/') { -1 } else { 1 };
        rest = &rest[end + 1..];
    }
    Ok((factor, exp, dim))
}

/// `literal × 10^exp` read as one decimal literal when `literal` is a plain number, so that
/// the result is the double nearest the exact decimal value.
fn shift_decimal(literal: &str, value: f64, exp: i32) -> f64 {
    if exp == 0 {
        return value;
    }
    let lit = literal.trim();
    if lit.parse::<f64>().is_ok() {
        let (mantissa, e0) = match lit.find(['e', 'E']) {
            Some(i) => (&lit[..i], lit[i + 1..].parse::<i32>().unwrap_or(0)),
            None => (lit, 0),
        };
        if let Ok(v) = format!("{mantissa}e{}", e0 + exp).parse::<f64>() {
            return v;
        }
    }
    value * 10f64.powi(exp)
}

/// Reads `"NUMBER UNIT"` (or a bare number expression, which is dimensionless).
pub fn parse_quantity(text: &str) -> Result<Quantity, UnitError> {
    let t = text.trim();
    // The number part ends at the first whitespace; without whitespace, at the first
    // letter that does not start `pi` / `e` exponent (so `45mm` also reads).
    let split = match t.find(char::is_whitespace) {
        Some(i) => i,
        None => number_end(t),
    };
    let (num, unit) = t.split_at(split);
    if num.is_empty() {
        // No number at all (`nan`, `mm`): say what was written.
        return Err(UnitError::BadNumber {
            text: t.to_string(),
        });
    }
    let value = parse_number_expr(num)?;
    let unit = unit.trim();
    if unit.is_empty() {
        return Ok(Quantity {
            value,
            dimension: Dimension::NONE,
        });
    }
    let (factor, exp, dimension) = parse_unit_parts(unit)?;
    let shifted = shift_decimal(num, value, exp);
    Ok(Quantity {
        value: if factor == 1.0 {
            shifted
        } else {
            shifted * factor
        },
        dimension,
    })
}

fn number_end(t: &str) -> usize {
    let b = t.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        let exp = (c == b'e' || c == b'E')
            && i > 0
            && b[i - 1].is_ascii_digit()
            && b.get(i + 1)
                .is_some_and(|n| n.is_ascii_digit() || *n == b'-' || *n == b'+');
        if c.is_ascii_digit() || matches!(c, b'.' | b'-' | b'+' | b'*' | b'/') || exp {
            i += 1;
        } else if t[i..].starts_with("pi") {
            i += 2;
        } else {
            break;
        }
    }
    i
}

/// A readable name of a dimension with its SI unit, e.g. `length (m)`.
pub fn describe(d: Dimension) -> String {
    let named = [
        (Dimension::NONE, "pure number"),
        (Dimension::LENGTH, "length (m)"),
        (Dimension::ANGLE, "angle (rad)"),
        (Dimension::TIME, "time (s)"),
        (Dimension::LINEAR_SPEED, "linear speed (m/s)"),
        (Dimension::ANGULAR_SPEED, "angular speed (rad/s)"),
        (Dimension::FREQUENCY, "frequency (1/s)"),
        (Dimension::PER_LINEAR_SPEED, "weight per linear speed (s/m)"),
        (
            Dimension::PER_ANGULAR_SPEED,
            "weight per angular speed (s/rad)",
        ),
        (Dimension::MASS, "mass (kg)"),
        (Dimension::CURRENT, "current (A)"),
        (Dimension::VOLTAGE, "voltage (V)"),
        (Dimension::RESISTANCE, "resistance (ohm)"),
        (Dimension::TORQUE, "torque (N*m)"),
        (Dimension::TORQUE_CONSTANT, "torque constant (N*m/A)"),
        (Dimension::INERTIA, "inertia (kg*m^2)"),
    ];
    if let Some((_, n)) = named.iter().find(|(x, _)| *x == d) {
        return n.to_string();
    }
    format!("{} (SI)", si_unit(d))
}

/// [`describe`] with its indefinite article: `a length (m)`, `an angle (rad)`.
pub fn describe_a(d: Dimension) -> String {
    let t = describe(d);
    let article = if t.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {t}")
}

/// The SI unit string of a dimension, e.g. `m/s`, `rad/s`, `s/rad`, `kg*m^2/(s^3*A)`.
pub fn si_unit(d: Dimension) -> String {
    let e = d.exponents();
    let names = ["m", "kg", "s", "A", "rad"];
    let term = |n: &str, p: i8| {
        if p == 1 {
            n.to_string()
        } else {
            format!("{n}^{p}")
        }
    };
    let up: Vec<String> = names
        .iter()
        .zip(e)
        .filter(|(_, p)| *p > 0)
        .map(|(n, p)| term(n, p))
        .collect();
    let down: Vec<String> = names
        .iter()
        .zip(e)
        .filter(|(_, p)| *p < 0)
        .map(|(n, p)| term(n, -p))
        .collect();
    let num = if up.is_empty() {
        "1".to_string()
    } else {
        up.join("*")
    };
    match down.len() {
        0 => num,
        1 => format!("{num}/{}", down[0]),
        _ => format!("{num}/({})", down.join("*")),
    }
}

/// An example of a correctly written quantity of dimension `d`, for error messages.
pub fn example(d: Dimension) -> &'static str {
    match d {
        x if x == Dimension::LENGTH => "\"45 mm\"",
        x if x == Dimension::ANGLE => "\"80 deg\"",
        x if x == Dimension::TIME => "\"10 ms\"",
        x if x == Dimension::LINEAR_SPEED => "\"1 mm/s\"",
        x if x == Dimension::ANGULAR_SPEED => "\"5 deg/s\"",
        x if x == Dimension::FREQUENCY => "\"100 Hz\"",
        x if x == Dimension::PER_LINEAR_SPEED => "\"1000 s/mm\"",
        x if x == Dimension::PER_ANGULAR_SPEED => "\"1000 s/rad\"",
        x if x == Dimension::NONE => "3",
        _ => "a number in SI",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(s: &str) -> Quantity {
        parse_quantity(s).unwrap()
    }

    #[test]
    fn reads_common_units() {
        assert_eq!(q("45 mm").value, 0.045);
        assert_eq!(q("45 mm").dimension, Dimension::LENGTH);
        assert!((q("80 deg").value - 80.0 * PI / 180.0).abs() < 1e-16);
        assert_eq!(q("1 deg/s").dimension, Dimension::ANGULAR_SPEED);
        assert_eq!(q("1 mm/s").value, 1e-3);
        assert_eq!(q("10 ms").value, 0.01);
        assert_eq!(q("1e-4 mm").value, 1e-7);
        assert_eq!(q("-100 mm").value, -0.1);
        assert_eq!(q("45mm").value, 0.045);
    }

    #[test]
    fn reads_compound_units_and_expressions() {
        let w = q("1000 s/mm");
        assert_eq!(w.dimension, Dimension::PER_LINEAR_SPEED);
        assert!((w.value - 1e6).abs() < 1e-9);
        let w = q("0.1*pi/180 s/rad");
        assert_eq!(w.dimension, Dimension::PER_ANGULAR_SPEED);
        assert!((w.value - 0.1 * PI / 180.0).abs() < 1e-18);
        assert_eq!(q("3 kg*m^2").dimension, Dimension::INERTIA);
        assert_eq!(q("2 N*m/A").dimension, Dimension::TORQUE_CONSTANT);
        assert_eq!(q("5 V").dimension, Dimension::VOLTAGE);
        assert_eq!(q("1 ohm").dimension, Dimension::RESISTANCE);
        assert_eq!(q("100 1/s").dimension, Dimension::FREQUENCY);
        assert_eq!(q("100 Hz").dimension, Dimension::FREQUENCY);
        assert_eq!(q("2 N·m").dimension, Dimension::TORQUE);
    }

    #[test]
    fn rejects_bad_text() {
        assert!(matches!(
            parse_quantity("45 furlongs"),
            Err(UnitError::UnknownUnit { .. })
        ));
        assert!(matches!(
            parse_quantity("abc mm"),
            Err(UnitError::BadNumber { .. })
        ));
        assert!(parse_quantity("").is_err());
        assert!(parse_quantity("1 mm/").is_err());
        assert!(parse_quantity("1 m^x").is_err());
    }
}
