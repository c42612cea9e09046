//! Procedural textures: seeded value noise, band-limited fractal noise (octaves finer than the
//! pixel footprint are dropped, so distant surfaces do not alias into salt-and-pepper noise), and
//! the materials of the aviary (concrete, rusted bars, bark, plywood, grass, foliage, sky).
//! Colours are sRGB in [0, 1].

use super::rng::hash3_unit;
use nalgebra::{Point3, Vector3};

/// RGB colour, sRGB, each channel in [0, 1].
pub type Rgb = Vector3<f64>;

pub fn rgb(r: f64, g: f64, b: f64) -> Rgb {
    Vector3::new(r, g, b)
}

#[inline]
fn smooth(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

#[inline]
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// 3D value noise in [0, 1) with a smooth (C1) interpolation between lattice values.
pub fn value_noise3(p: &Point3<f64>, seed: u64) -> f64 {
    let (xf, yf, zf) = (p.x.floor(), p.y.floor(), p.z.floor());
    let (xi, yi, zi) = (xf as i64, yf as i64, zf as i64);
    let (tx, ty, tz) = (smooth(p.x - xf), smooth(p.y - yf), smooth(p.z - zf));
    let h = |dx: i64, dy: i64, dz: i64| hash3_unit(xi + dx, yi + dy, zi + dz, seed);
    let x00 = lerp(h(0, 0, 0), h(1, 0, 0), tx);
    let x10 = lerp(h(0, 1, 0), h(1, 1, 0), tx);
    let x01 = lerp(h(0, 0, 1), h(1, 0, 1), tx);
    let x11 = lerp(h(0, 1, 1), h(1, 1, 1), tx);
    lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz)
}

/// 2D value noise in [0, 1).
pub fn value_noise2(x: f64, y: f64, seed: u64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (xi, yi) = (xf as i64, yf as i64);
    let (tx, ty) = (smooth(x - xf), smooth(y - yf));
    let h = |dx: i64, dy: i64| hash3_unit(xi + dx, yi + dy, 0, seed);
    lerp(lerp(h(0, 0), h(1, 0), tx), lerp(h(0, 1), h(1, 1), tx), ty)
}

/// Fractal noise of 2D value noise, centred on 0 (roughly in [-0.5, 0.5]): octaves from
/// `largest_m` down, halving, stopping before the wavelength falls below twice `footprint_m`.
pub fn fbm2(x: f64, y: f64, largest_m: f64, octaves: u32, footprint_m: f64, seed: u64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut wavelength = largest_m;
    for o in 0..octaves {
        if wavelength < 2.0 * footprint_m {
            break;
        }
        // Fade the last octave in as it approaches the cut-off instead of switching it.
        let fade = (wavelength / (2.0 * footprint_m) - 1.0).clamp(0.0, 1.0);
        let n = value_noise2(x / wavelength, y / wavelength, seed.wrapping_add(o as u64 * 7919)) - 0.5;
        sum += amp * n * fade;
        amp *= 0.5;
        wavelength *= 0.5;
    }
    sum
}

/// As [`fbm2`] in 3D.
pub fn fbm3(p: &Point3<f64>, largest_m: f64, octaves: u32, footprint_m: f64, seed: u64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut wavelength = largest_m;
    for o in 0..octaves {
        if wavelength < 2.0 * footprint_m {
            break;
        }
        let fade = (wavelength / (2.0 * footprint_m) - 1.0).clamp(0.0, 1.0);
        let n = value_noise3(&(p / wavelength), seed.wrapping_add(o as u64 * 7919)) - 0.5;
        sum += amp * n * fade;
        amp *= 0.5;
        wavelength *= 0.5;
    }
    sum
}

/// Scattered small spots (seeds, droppings, grit) on a plane: cells of `cell_m`, each holding a
/// spot with probability `density`. Returns the spot's coverage in [0, 1] (antialiased by the
/// footprint) and a per-spot random value for its colour.
pub fn spots2(
    x: f64,
    y: f64,
    cell_m: f64,
    density: f64,
    radius_m: (f64, f64),
    footprint_m: f64,
    seed: u64,
) -> (f64, f64) {
    let cx = (x / cell_m).floor() as i64;
    let cy = (y / cell_m).floor() as i64;
    let mut best = (0.0f64, 0.0f64);
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (ix, iy) = (cx + dx, cy + dy);
            if hash3_unit(ix, iy, 1, seed) >= density {
                continue;
            }
            let sx = (ix as f64 + hash3_unit(ix, iy, 2, seed)) * cell_m;
            let sy = (iy as f64 + hash3_unit(ix, iy, 3, seed)) * cell_m;
            let r = lerp(radius_m.0, radius_m.1, hash3_unit(ix, iy, 4, seed));
            // Slightly elongated spots read more like seeds and droppings than discs.
            let ang = hash3_unit(ix, iy, 5, seed) * std::f64::consts::PI;
            let (s, c) = ang.sin_cos();
            let (ux, uy) = (x - sx, y - sy);
            let a = (ux * c + uy * s) / 1.6;
            let b = -ux * s + uy * c;
            let d = (a * a + b * b).sqrt();
            let edge = footprint_m.max(1e-4);
            let cover = ((r - d) / edge + 0.5).clamp(0.0, 1.0);
            if cover > best.0 {
                best = (cover, hash3_unit(ix, iy, 6, seed));
            }
        }
    }
    best
}

/// Fraction of a pixel footprint of width `s` centred at `u` covered by wires of width `w`
/// repeating every `pitch` (a box filter of a periodic step: exact for any footprint).
pub fn wire_coverage_1d(u: f64, w: f64, pitch: f64, s: f64) -> f64 {
    let integral = |x: f64| {
        let k = (x / pitch).floor();
        k * w + (x - k * pitch).min(w)
    };
    let s = s.max(1e-6);
    ((integral(u + 0.5 * s) - integral(u - 0.5 * s)) / s).clamp(0.0, 1.0)
}

/// Mixes two colours.
pub fn mix(a: &Rgb, b: &Rgb, t: f64) -> Rgb {
    a + (b - a) * t.clamp(0.0, 1.0)
}

/// The concrete floor: grey with low-frequency blotches, stains, grain, hairline cracks and
/// scattered debris (seed husks, droppings).
pub fn concrete(x: f64, y: f64, footprint_m: f64, seed: u64) -> Rgb {
    let base = rgb(0.63, 0.61, 0.57);
    let blotch = fbm2(x, y, 1.2, 7, footprint_m, seed ^ 11);
    let grain = fbm2(x, y, 0.02, 3, footprint_m, seed ^ 12);
    let mut c = base * (1.0 + 0.35 * blotch + 0.25 * grain);
    // Brown stains (rust, water marks).
    let stain = fbm2(x + 13.1, y - 7.7, 0.8, 5, footprint_m, seed ^ 13);
    let stain_t = ((stain - 0.12) * 6.0).clamp(0.0, 1.0);
    c = mix(&c, &rgb(0.48, 0.40, 0.32), 0.6 * stain_t);
    // Hairline cracks where a noise field crosses its median.
    let crack_field = value_noise2(x * 1.7, y * 1.7, seed ^ 14) + 0.3 * value_noise2(x * 9.0, y * 9.0, seed ^ 15);
    let crack_w = 0.004_f64.max(footprint_m * 0.5);
    let crack = (1.0 - ((crack_field - 0.65).abs() / (crack_w * 0.8)).min(1.0)) * (0.004 / crack_w).min(1.0);
    let crack_mask = (value_noise2(x * 0.8, y * 0.8, seed ^ 17) - 0.55).max(0.0) * 2.2;
    c *= 1.0 - 0.25 * crack * crack_mask.min(1.0);
    // Debris.
    let (cover, v) = spots2(x, y, 0.06, 0.1, (0.0015, 0.005), footprint_m, seed ^ 16);
    if cover > 0.0 {
        let spot = if v < 0.4 {
            rgb(0.25, 0.2, 0.15)
        } else if v < 0.75 {
            rgb(0.62, 0.5, 0.3)
        } else {
            rgb(0.88, 0.86, 0.8)
        };
        c = mix(&c, &spot, cover);
    }
    c
}

/// Painted square steel tube, brown-red with rust flecks.
pub fn bar(p: &Point3<f64>, footprint_m: f64, seed: u64) -> Rgb {
    let base = rgb(0.40, 0.19, 0.15);
    let n = fbm3(p, 0.3, 6, footprint_m, seed ^ 21);
    let fleck = fbm3(p, 0.02, 2, footprint_m, seed ^ 22);
    let mut c = base * (1.0 + 0.4 * n);
    if fleck > 0.12 {
        c = mix(&c, &rgb(0.55, 0.32, 0.2), 0.6);
    }
    c
}

/// Bark of a dead branch: grey-brown with streaks along the branch (`axial` metres along it,
/// `around` radians around it).
pub fn bark(axial: f64, around: f64, radius_m: f64, footprint_m: f64, seed: u64) -> Rgb {
    let circ = around * radius_m;
    let streak = fbm2(axial * 0.25, circ * 3.0, 0.05, 5, footprint_m, seed ^ 31);
    let knots = fbm2(axial, circ, 0.15, 4, footprint_m, seed ^ 32);
    let base = rgb(0.50, 0.44, 0.37);
    let c = base * (1.0 + 0.6 * streak + 0.3 * knots);
    if knots > 0.17 {
        return c * 0.55;
    }
    c
}

/// Plywood of a nest box: light tan with grain lines along `along`.
pub fn plywood(along: f64, across: f64, footprint_m: f64, seed: u64) -> Rgb {
    let warp = fbm2(along, across, 0.3, 4, footprint_m, seed ^ 41);
    let grain_wavelength = 0.006;
    let g = if grain_wavelength > 2.0 * footprint_m {
        0.5 + 0.5 * ((across + 0.08 * warp) / grain_wavelength * std::f64::consts::TAU).sin()
    } else {
        0.5
    };
    let base = rgb(0.74, 0.60, 0.42);
    base * (1.0 + 0.12 * (g - 0.5) + 0.3 * warp)
}

/// Grass beyond the enclosures.
pub fn grass(x: f64, y: f64, footprint_m: f64, seed: u64) -> Rgb {
    let n = fbm2(x, y, 3.0, 8, footprint_m, seed ^ 51);
    let dry = fbm2(x + 40.0, y, 6.0, 4, footprint_m, seed ^ 52);
    let green = rgb(0.33, 0.46, 0.22) * (1.0 + 0.6 * n);
    mix(&green, &rgb(0.55, 0.50, 0.35), ((dry + 0.05) * 4.0).clamp(0.0, 0.8))
}

/// Pine foliage (cut trees in the neighbouring enclosures, the treeline).
pub fn foliage(p: &Point3<f64>, footprint_m: f64, seed: u64) -> Rgb {
    let n = fbm3(p, 0.4, 7, footprint_m, seed ^ 61);
    let needles = fbm3(p, 0.05, 4, footprint_m, seed ^ 62);
    let c = rgb(0.26, 0.34, 0.21) * (1.0 + 1.6 * n + 2.0 * needles);
    if n + needles < -0.12 {
        return rgb(0.1, 0.11, 0.08);
    }
    if needles > 0.12 {
        return rgb(0.45, 0.5, 0.38);
    }
    c
}

/// Overcast sky with faint cloud structure, by direction.
pub fn sky(dir: &Vector3<f64>, seed: u64) -> Rgb {
    let elev = dir.z.clamp(0.0, 1.0);
    let base = mix(&rgb(0.86, 0.87, 0.88), &rgb(0.74, 0.77, 0.82), elev);
    let q = Point3::new(dir.x * 3.0, dir.y * 3.0, dir.z * 3.0);
    base * (1.0 + 0.08 * fbm3(&q, 1.0, 5, 0.005, seed ^ 71))
}

/// Horizontal siding of a shed.
pub fn siding(p: &Point3<f64>, footprint_m: f64, seed: u64) -> Rgb {
    let board = 0.15;
    let groove = if board > 2.0 * footprint_m && (p.z / board).fract() < 0.08 { 0.75 } else { 1.0 };
    rgb(0.86, 0.86, 0.84) * groove * (1.0 + 0.15 * fbm3(p, 1.0, 5, footprint_m, seed ^ 81))
}
