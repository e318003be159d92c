//! The one switch between f32 and f64: a sealed scalar trait and a small
//! 3-vector generic over it.
//!
//! Every precision-dependent algorithm of the workspace (flattening, the CPU
//! casters) is written once against [`Real`] and instantiated for `f32` and
//! `f64` at the crate boundary. Tolerances come from [`Real::EPSILON`] through
//! [`Real::gamma_bound`] (pbrt's `γ(n) = nε/(1−nε)`), never from literals.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A floating-point precision the casters run in: `f32` or `f64`.
pub trait Real:
    sealed::Sealed
    + Copy
    + Debug
    + Default
    + PartialOrd
    + Send
    + Sync
    + bytemuck::Pod
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + 'static
{
    /// Name used on the command line and in reports (`"f32"`, `"f64"`).
    const NAME: &'static str;
    /// The run-time name of this precision.
    const PRECISION: Precision;
    /// The explicit padding that ends a [`crate::flat::TriRecord`] in this
    /// precision (none in f32; 4 bytes in f64, where the record's last
    /// `u32` would leave them implicit).
    type TriPad: Copy + Debug + Default + PartialEq + Send + Sync + 'static;
    /// Machine epsilon (unit roundoff × 2).
    const EPSILON: Self;
    /// Positive infinity.
    const INFINITY: Self;
    /// Largest finite value.
    const MAX: Self;
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Rounds an `f64` to this precision.
    fn from_f64(x: f64) -> Self;
    /// Widens to `f64` (exact).
    fn to_f64(self) -> f64;
    /// Converts a small integer exactly.
    fn from_u32(x: u32) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Minimum (non-NaN operand wins).
    fn min(self, o: Self) -> Self;
    /// Maximum (non-NaN operand wins).
    fn max(self, o: Self) -> Self;
    /// Floor.
    fn floor(self) -> Self;
    /// Whether the value is finite.
    fn is_finite(self) -> bool;
    /// Converts to `i64` by truncation (saturating).
    fn to_i64(self) -> i64;
    /// pbrt's bound on the relative error of `n` chained roundings:
    /// `γ(n) = nε/(1−nε)` with ε the unit roundoff (`EPSILON / 2`).
    fn gamma_bound(n: u32) -> Self {
        let e = Self::EPSILON * Self::from_f64(0.5);
        let ne = Self::from_u32(n) * e;
        ne / (Self::ONE - ne)
    }
}

macro_rules! impl_real {
    ($t:ty, $name:literal, $precision:ident, $pad:ty) => {
        impl Real for $t {
            const NAME: &'static str = $name;
            const PRECISION: Precision = Precision::$precision;
            type TriPad = $pad;
            const EPSILON: Self = <$t>::EPSILON;
            const INFINITY: Self = <$t>::INFINITY;
            const MAX: Self = <$t>::MAX;
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn from_u32(x: u32) -> Self {
                x as $t
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                <$t>::min(self, o)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline(always)]
            fn floor(self) -> Self {
                <$t>::floor(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline(always)]
            fn to_i64(self) -> i64 {
                self as i64
            }
        }
    };
}
impl_real!(f32, "f32", F32, [u32; 0]);
impl_real!(f64, "f64", F64, [u32; 1]);

/// A 3-vector in precision `S`. Plain data; `#[repr(C)]` so `[S; 3]` and
/// `V3<S>` have the same layout.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct V3<S> {
    /// x component.
    pub x: S,
    /// y component.
    pub y: S,
    /// z component.
    pub z: S,
}

impl<S: Real> V3<S> {
    /// Builds a vector.
    #[inline(always)]
    pub fn new(x: S, y: S, z: S) -> Self {
        Self { x, y, z }
    }
    /// All components equal to `s`.
    #[inline(always)]
    pub fn splat(s: S) -> Self {
        Self::new(s, s, s)
    }
    /// Rounds an f64 vector to precision `S`.
    #[inline(always)]
    pub fn from_dvec3(v: glam::DVec3) -> Self {
        Self::new(S::from_f64(v.x), S::from_f64(v.y), S::from_f64(v.z))
    }
    /// From an array.
    #[inline(always)]
    pub fn from_array(a: [S; 3]) -> Self {
        Self::new(a[0], a[1], a[2])
    }
    /// Widens to f64.
    #[inline(always)]
    pub fn to_dvec3(self) -> glam::DVec3 {
        glam::DVec3::new(self.x.to_f64(), self.y.to_f64(), self.z.to_f64())
    }
    /// To an array.
    #[inline(always)]
    pub fn to_array(self) -> [S; 3] {
        [self.x, self.y, self.z]
    }
    /// Component by axis index 0..3.
    #[inline(always)]
    pub fn get(self, axis: usize) -> S {
        match axis {
            0 => self.x,
            1 => self.y,
            _ => self.z,
        }
    }
    /// Dot product.
    #[inline(always)]
    pub fn dot(self, o: Self) -> S {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    /// Cross product.
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    /// Euclidean length.
    #[inline(always)]
    pub fn length(self) -> S {
        self.dot(self).sqrt()
    }
    /// Unit vector in the same direction.
    #[inline(always)]
    pub fn normalize(self) -> Self {
        self * (S::ONE / self.length())
    }
    /// Component-wise absolute value.
    #[inline(always)]
    pub fn abs(self) -> Self {
        Self::new(self.x.abs(), self.y.abs(), self.z.abs())
    }
    /// Component-wise minimum.
    #[inline(always)]
    pub fn min(self, o: Self) -> Self {
        Self::new(self.x.min(o.x), self.y.min(o.y), self.z.min(o.z))
    }
    /// Component-wise maximum.
    #[inline(always)]
    pub fn max(self, o: Self) -> Self {
        Self::new(self.x.max(o.x), self.y.max(o.y), self.z.max(o.z))
    }
    /// Largest component.
    #[inline(always)]
    pub fn max_element(self) -> S {
        self.x.max(self.y).max(self.z)
    }
    /// Component-wise product.
    #[inline(always)]
    pub fn mul_elem(self, o: Self) -> Self {
        Self::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
}

impl<S: Real> Add for V3<S> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl<S: Real> Sub for V3<S> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl<S: Real> Mul<S> for V3<S> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: S) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}
impl<S: Real> Neg for V3<S> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precision_modes_parse_their_names_and_cycle_through_all() {
        let mut m = PrecisionMode::F32;
        for _ in 0..PrecisionMode::ALL.len() {
            assert_eq!(m.name().parse::<PrecisionMode>(), Ok(m));
            assert_eq!(m.needs()[0], m.first_pass());
            m = m.next();
        }
        assert_eq!(m, PrecisionMode::F32);
        assert_eq!(
            PrecisionMode::Adaptive.needs(),
            [Precision::F32, Precision::F64]
        );
        assert!("f16".parse::<PrecisionMode>().is_err());
        assert_eq!(PrecisionMode::from(Precision::F64), PrecisionMode::F64);
    }

    #[test]
    fn gamma_is_tiny_and_monotone() {
        assert!(f64::gamma_bound(1) > 0.0 && f64::gamma_bound(1) < 1.2e-16);
        assert!(f32::gamma_bound(3) > f32::gamma_bound(2));
        assert!(f32::gamma_bound(1) < 6.0e-8 && f32::gamma_bound(1) > 5.9e-8);
    }

    #[test]
    fn vector_ops_match_glam() {
        let a = glam::DVec3::new(1.0, -2.0, 0.5);
        let b = glam::DVec3::new(0.25, 3.0, -4.0);
        let (va, vb) = (V3::<f64>::from_dvec3(a), V3::<f64>::from_dvec3(b));
        assert_eq!(va.cross(vb).to_dvec3(), a.cross(b));
        assert_eq!(va.dot(vb), a.dot(b));
        assert_eq!((va - vb).to_dvec3(), a - b);
        assert!((va.normalize().length() - 1.0).abs() < 1e-15);
    }
}

/// A precision chosen at run time (the concrete boundary type for
/// [`Real`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Precision {
    /// Single precision.
    #[default]
    F32,
    /// Double precision.
    F64,
}

impl Precision {
    /// The index of this precision in a pair kept per precision (f32 0,
    /// f64 1).
    pub const fn slot(self) -> usize {
        match self {
            Precision::F32 => 0,
            Precision::F64 => 1,
        }
    }

    /// `"f32"` or `"f64"`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

/// How a frame is cast: in one precision throughout, or adaptive — f32,
/// with the rays whose f32 answer is uncertain cast again in f64. What
/// `--precision` names; the casters that have the adaptive mode say so in
/// their registries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum PrecisionMode {
    /// f32 throughout.
    #[default]
    F32,
    /// f64 throughout.
    F64,
    /// f32, the uncertain rays recast in f64.
    Adaptive,
}

impl PrecisionMode {
    /// Every mode, in the order a user cycles through them.
    pub const ALL: [PrecisionMode; 3] = [Self::F32, Self::F64, Self::Adaptive];

    /// The name `--precision` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F64 => "f64",
            Self::Adaptive => "adaptive",
        }
    }

    /// The precision of the frame's first pass (adaptive: f32), which its
    /// answers are checked in.
    pub fn first_pass(self) -> Precision {
        match self {
            Self::F64 => Precision::F64,
            Self::F32 | Self::Adaptive => Precision::F32,
        }
    }

    /// The precisions whose flattened scene the mode casts with.
    pub fn needs(self) -> &'static [Precision] {
        match self {
            Self::F32 => &[Precision::F32],
            Self::F64 => &[Precision::F64],
            Self::Adaptive => &[Precision::F32, Precision::F64],
        }
    }

    /// The mode after this one in [`PrecisionMode::ALL`], wrapping.
    pub fn next(self) -> Self {
        let i = Self::ALL.iter().position(|&m| m == self).unwrap_or(0);
        Self::ALL[(i + 1) % Self::ALL.len()]
    }
}

impl From<Precision> for PrecisionMode {
    fn from(p: Precision) -> Self {
        match p {
            Precision::F32 => Self::F32,
            Precision::F64 => Self::F64,
        }
    }
}

impl std::fmt::Display for PrecisionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PrecisionMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown precision `{s}` (expected f32, f64 or adaptive)"))
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            _ => Err(format!("unknown precision `{s}` (expected f32 or f64)")),
        }
    }
}
