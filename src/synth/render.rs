//! Image formation: per-pixel rays through the exact fisheye model of each camera, the static
//! scene ray-cast once per camera (colour, depth and primitive id), and per frame the birds
//! ray-cast inside their projected boxes against that depth buffer (a z-buffer), which gives the
//! frame, each bird's visible silhouette box and its visible fraction. Without video the same
//! depth test runs on a sparse pixel grid.

use super::birds::{bird_colour, BirdPart};
use super::raycast::Ray;
use super::scene::{light, Scene};
use crate::geometry::Camera;
use nalgebra::{Matrix3, Point2, Point3, Vector3};
use rayon::prelude::*;

/// Rays of one camera: the inverse of its fisheye projection, per pixel.
#[derive(Debug, Clone)]
pub struct CameraRays {
    pub camera: Camera,
    centre: Point3<f64>,
    world_from_camera: Matrix3<f64>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
    k: [f64; 4],
    /// Largest distorted radius (normalised) the lens maps, i.e. θ_d at 89°.
    max_theta_d: f64,
    /// Angle one pixel subtends at the image centre, radians.
    pub pixel_angle: f64,
}

impl CameraRays {
    pub fn new(camera: &Camera) -> Self {
        let k = [0, 1, 2, 3].map(|i| camera.dist.get(i).copied().unwrap_or(0.0));
        let theta_d = |t: f64| {
            let t2 = t * t;
            t * (1.0 + k[0] * t2 + k[1] * t2 * t2 + k[2] * t2.powi(3) + k[3] * t2.powi(4))
        };
        Self {
            camera: camera.clone(),
            centre: camera.centre_in_world(),
            world_from_camera: camera.camera_from_world_rotation().transpose(),
            fx: camera.k[(0, 0)],
            fy: camera.k[(1, 1)],
            cx: camera.k[(0, 2)],
            cy: camera.k[(1, 2)],
            skew: camera.k[(0, 1)],
            k,
            max_theta_d: theta_d(89f64.to_radians()),
            pixel_angle: 1.0 / camera.k[(0, 0)],
        }
    }

    /// The world ray through pixel (u, v) (pixel centres at integers), for OpenCV's fisheye model;
    /// `None` beyond the lens's 89° limit.
    #[inline]
    pub fn ray(&self, u: f64, v: f64) -> Option<Ray> {
        let yd = (v - self.cy) / self.fy;
        let xd = (u - self.cx - self.skew * yd) / self.fx;
        let rd = (xd * xd + yd * yd).sqrt();
        let dir_cam = if rd < 1e-12 {
            Vector3::new(0.0, 0.0, 1.0)
        } else {
            if rd >= self.max_theta_d {
                return None;
            }
            let k = &self.k;
            // Newton on θ·(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸) = rd; the function is monotonic (checked
            // when the scene is built), so this converges from θ = rd.
            let mut theta = rd;
            for _ in 0..8 {
                let t2 = theta * theta;
                let poly = 1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])));
                let dpoly = 1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])));
                let step = (theta * poly - rd) / dpoly;
                theta -= step;
                if step.abs() < 1e-14 {
                    break;
                }
            }
            let s = theta.sin() / rd;
            Vector3::new(xd * s, yd * s, theta.cos())
        };
        Some(Ray { origin: self.centre, dir: (self.world_from_camera * dir_cam).normalize() })
    }

    pub fn width(&self) -> usize {
        self.camera.width as usize
    }

    pub fn height(&self) -> usize {
        self.camera.height as usize
    }
}

/// The static scene as one camera sees it.
#[derive(Debug, Clone)]
pub struct StaticView {
    pub width: usize,
    pub height: usize,
    /// BGR, 8 bits, row-major (empty when rendered without colour).
    pub bgr: Vec<u8>,
    /// Distance along the pixel-centre ray to the first opaque surface, metres.
    pub depth: Vec<f32>,
    /// Index of the static primitive seen at the pixel centre (`u32::MAX`: ground or sky).
    pub primitive: Vec<u32>,
}

/// Sub-pixel offsets of the 4-ray pattern (a rotated grid; the first ray is the pixel centre).
const SUBSAMPLES: [(f64, f64); 4] = [(0.0, 0.0), (-0.375, -0.125), (0.125, -0.375), (0.25, 0.375)];

fn to_u8(v: f64) -> u8 {
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

/// One rendered row of the static scene.
struct StaticRow {
    y: usize,
    depth: Vec<f32>,
    primitive: Vec<u32>,
    bgr: Vec<u8>,
}

/// Renders the static scene for a camera (rows in parallel).
pub fn render_static(scene: &Scene, rays: &CameraRays, samples: u32, colour: bool) -> StaticView {
    let (w, h) = (rays.width(), rays.height());
    let mut depth = vec![f32::INFINITY; w * h];
    let mut primitive = vec![u32::MAX; w * h];
    let mut bgr = if colour { vec![0u8; w * h * 3] } else { Vec::new() };
    let n_sub = if samples >= 4 { 4 } else { 1 };
    let rows: Vec<StaticRow> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut d_row = vec![f32::INFINITY; w];
            let mut p_row = vec![u32::MAX; w];
            let mut c_row = if colour { vec![0u8; w * 3] } else { Vec::new() };
            for x in 0..w {
                if !colour {
                    if let Some(ray) = rays.ray(x as f64, y as f64) {
                        let (t, prim) = scene.depth(&ray);
                        d_row[x] = t as f32;
                        p_row[x] = prim.map(|i| i as u32).unwrap_or(u32::MAX);
                    }
                } else {
                    let mut acc = Vector3::zeros();
                    let mut n = 0.0;
                    for (k, (dx, dy)) in SUBSAMPLES.iter().take(n_sub).enumerate() {
                        if let Some(ray) = rays.ray(x as f64 + dx, y as f64 + dy) {
                            let seen = scene.shade_and_depth(&ray, rays.pixel_angle);
                            if k == 0 {
                                // The pixel-centre ray also gives the depth and id buffers.
                                d_row[x] = seen.depth as f32;
                                p_row[x] = seen.primitive.map(|i| i as u32).unwrap_or(u32::MAX);
                            }
                            acc += seen.colour;
                            n += 1.0;
                        }
                    }
                    if n > 0.0 {
                        acc /= n;
                    }
                    c_row[3 * x] = to_u8(acc.z);
                    c_row[3 * x + 1] = to_u8(acc.y);
                    c_row[3 * x + 2] = to_u8(acc.x);
                }
            }
            StaticRow { y, depth: d_row, primitive: p_row, bgr: c_row }
        })
        .collect();
    for row in rows {
        let y = row.y;
        depth[y * w..(y + 1) * w].copy_from_slice(&row.depth);
        primitive[y * w..(y + 1) * w].copy_from_slice(&row.primitive);
        if colour {
            bgr[y * w * 3..(y + 1) * w * 3].copy_from_slice(&row.bgr);
        }
    }
    StaticView { width: w, height: h, bgr, depth, primitive }
}

/// A bird's ellipsoids, prepared for one frame.
#[derive(Debug, Clone)]
pub struct BirdShape {
    /// Index into the frame's birds.
    pub index: usize,
    pub parts: Vec<BirdPart>,
    pub brightness: f64,
}

impl BirdShape {
    /// Nearest hit of a ray on any part: distance, part index, unit-sphere point.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<(f64, usize, Vector3<f64>)> {
        let mut best: Option<(f64, usize, Vector3<f64>)> = None;
        for (i, p) in self.parts.iter().enumerate() {
            let limit = best.map(|b| b.0).unwrap_or(f64::INFINITY);
            if let Some((t, u)) = p.shape.intersect_local(ray, limit) {
                best = Some((t, i, u));
            }
        }
        best
    }
}

/// The exact outline box of a bird in a camera (union of its ellipsoids' silhouettes, each
/// traced along its contour generator), in pixels; `None` when any part is behind the camera
/// or the camera is inside a part.
pub fn geometric_box(camera: &Camera, bird: &BirdShape) -> Option<[f64; 4]> {
    const N: usize = 24;
    let centre = camera.centre_in_world();
    let mut bx = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for part in &bird.parts {
        let e = &part.shape;
        let c = e.unit_from_world * (centre - e.centre);
        let n2 = c.norm_squared();
        if n2 <= 1.0 + 1e-9 {
            return None;
        }
        let q = c / n2;
        let rho = (1.0 - 1.0 / n2).sqrt();
        let axis = c.normalize();
        let helper = if axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let e1 = axis.cross(&helper).normalize();
        let e2 = axis.cross(&e1);
        let world_from_unit = e.world_from_local * Matrix3::from_diagonal(&e.radii);
        let mut pb = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for k in 0..N {
            let a = std::f64::consts::TAU * k as f64 / N as f64;
            let pu = q + (e1 * a.cos() + e2 * a.sin()) * rho;
            let pw = e.centre + world_from_unit * pu;
            let px = camera.project(&pw)?;
            pb = [pb[0].min(px.x), pb[1].min(px.y), pb[2].max(px.x), pb[3].max(px.y)];
        }
        // The polygon's chords lie inside the outline: widen by the largest sagitta.
        let r_px = 0.5 * (pb[2] - pb[0]).max(pb[3] - pb[1]);
        let sag = r_px * (1.0 - (std::f64::consts::PI / N as f64).cos());
        bx = [bx[0].min(pb[0] - sag), bx[1].min(pb[1] - sag), bx[2].max(pb[2] + sag), bx[3].max(pb[3] + sag)];
    }
    Some(bx)
}

/// How much of a bird one camera sees in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BirdView {
    /// Index into the frame's birds.
    pub index: usize,
    /// Visible silhouette box `[xmin, ymin, xmax, ymax]`, pixel edges (a pixel centred at x
    /// spans x ± 0.5); `None` when no pixel of the bird is visible.
    pub box_px: Option<[f64; 4]>,
    /// Visible pixels ÷ the bird's whole silhouette (off-image parts count as hidden).
    pub visible_fraction: f64,
}

/// A rendered frame: the image and the z-buffer's per-pixel bird ids.
#[derive(Debug, Clone)]
pub struct Frame {
    pub bgr: Vec<u8>,
    /// Per pixel: 0 = static scene, otherwise 1 + the bird's index.
    pub bird_id: Vec<u16>,
    pub depth: Vec<f32>,
    pub views: Vec<BirdView>,
}

/// Pixel range (inclusive) a box covers, limited to `[-w/2, 1.5 w]` (for off-image counting).
fn pixel_range(bx: &[f64; 4], w: usize, h: usize) -> (i64, i64, i64, i64) {
    let (wl, hl) = (w as i64, h as i64);
    (
        (bx[0].floor() as i64).max(-wl / 2),
        (bx[1].floor() as i64).max(-hl / 2),
        (bx[2].ceil() as i64).min(wl + wl / 2),
        (bx[3].ceil() as i64).min(hl + hl / 2),
    )
}

/// A pixel-centre ray's hit on a bird: distance, part index, unit-sphere point, the ray.
type CentreHit = (f64, usize, Vector3<f64>, Ray);

/// Renders the birds over the static view: the frame, its bird-id buffer and each bird's view.
pub fn render_frame(
    rays: &CameraRays,
    static_view: &StaticView,
    birds: &[BirdShape],
    bird_samples: u32,
    noise: Option<(f64, u64)>,
) -> Frame {
    let (w, h) = (static_view.width, static_view.height);
    let mut bgr = static_view.bgr.clone();
    let mut depth = static_view.depth.clone();
    let mut bird_id = vec![0u16; w * h];
    let centre = rays.camera.centre_in_world();
    let mut order: Vec<(usize, f64, [f64; 4])> = birds
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            geometric_box(&rays.camera, b).map(|bx| (i, (b.parts[0].shape.centre - centre).norm(), bx))
        })
        .collect();
    // Far to near, so antialiased edges blend over what is behind them.
    order.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut silhouette = vec![0usize; birds.len()];
    let n_sub = if bird_samples >= 4 { 4 } else { 1 };
    for (i, _, bx) in &order {
        let bird = &birds[*i];
        let (x0, y0, x1, y1) = pixel_range(bx, w, h);
        let rw = (x1 - x0 + 1) as usize;
        let rh = (y1 - y0 + 1) as usize;
        // Pass 1: the pixel-centre rays decide the z-buffer, the id buffer and the silhouette.
        let mut centre: Vec<Option<CentreHit>> = vec![None; rw * rh];
        let mut depth_before = vec![f64::INFINITY; rw * rh];
        for y in y0..=y1 {
            for x in x0..=x1 {
                let Some(ray) = rays.ray(x as f64, y as f64) else { continue };
                let Some((t, part, u)) = bird.intersect(&ray) else { continue };
                silhouette[*i] += 1;
                let r = (y - y0) as usize * rw + (x - x0) as usize;
                centre[r] = Some((t, part, u, ray));
                if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                    let idx = y as usize * w + x as usize;
                    depth_before[r] = depth[idx] as f64;
                    if t < depth_before[r] {
                        depth[idx] = t as f32;
                        bird_id[idx] = (*i + 1) as u16;
                    }
                }
            }
        }
        // Pass 2: colour. Inside the silhouette one ray per pixel; on its edge (a pixel whose
        // centre status differs from a neighbour's) the sub-pixel rays give antialiased coverage.
        let shade = |hit: &CentreHit| {
            let (_, part, u, r) = hit;
            let p = &bird.parts[*part];
            let n = p.shape.normal_at(u);
            let n = if n.dot(&r.dir) > 0.0 { -n } else { n };
            bird_colour(p.part, u, bird.brightness) * light(&n)
        };
        for y in y0.max(0)..=y1.min(h as i64 - 1) {
            for x in x0.max(0)..=x1.min(w as i64 - 1) {
                let (rx, ry) = ((x - x0) as usize, (y - y0) as usize);
                let r = ry * rw + rx;
                let here = centre[r].is_some();
                let neighbour = |dx: i64, dy: i64| {
                    let (nx, ny) = (rx as i64 + dx, ry as i64 + dy);
                    nx >= 0
                        && ny >= 0
                        && (nx as usize) < rw
                        && (ny as usize) < rh
                        && centre[ny as usize * rw + nx as usize].is_some()
                };
                let edge = [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().any(|&(dx, dy)| neighbour(dx, dy) != here);
                let idx = y as usize * w + x as usize;
                // The depth behind this bird at this pixel (the z-buffer before pass 1 wrote it).
                let behind = if here { depth_before[r] } else { depth[idx] as f64 };
                let (acc, hits, n) = if edge && n_sub > 1 {
                    let mut acc = Vector3::zeros();
                    let mut hits = 0;
                    for (k, (dx, dy)) in SUBSAMPLES.iter().take(n_sub).enumerate() {
                        let hit = if k == 0 {
                            centre[r]
                        } else {
                            rays.ray(x as f64 + dx, y as f64 + dy)
                                .and_then(|ray| bird.intersect(&ray).map(|(t, part, u)| (t, part, u, ray)))
                        };
                        if let Some(hh) = hit.filter(|hh| hh.0 < behind) {
                            acc += shade(&hh);
                            hits += 1;
                        }
                    }
                    (acc, hits, n_sub)
                } else {
                    match centre[r].filter(|hh| hh.0 < behind) {
                        Some(hh) => (shade(&hh), 1, 1),
                        None => (Vector3::zeros(), 0, 1),
                    }
                };
                if hits > 0 {
                    let cover = hits as f64 / n as f64;
                    let c = acc / hits as f64;
                    let px = &mut bgr[3 * idx..3 * idx + 3];
                    for (ch, value) in [c.z, c.y, c.x].into_iter().enumerate() {
                        let old = px[ch] as f64 / 255.0;
                        px[ch] = to_u8(old + (value - old) * cover);
                    }
                }
            }
        }
    }
    let views = birds
        .iter()
        .enumerate()
        .map(|(i, _)| {
            let Some((_, _, bx)) = order.iter().find(|o| o.0 == i) else {
                return BirdView { index: i, box_px: None, visible_fraction: 0.0 };
            };
            let (x0, y0, x1, y1) = pixel_range(bx, w, h);
            let (x0, y0) = (x0.max(0), y0.max(0));
            let (x1, y1) = (x1.min(w as i64 - 1), y1.min(h as i64 - 1));
            let mut count = 0usize;
            let mut ext = [i64::MAX, i64::MAX, i64::MIN, i64::MIN];
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if bird_id[y as usize * w + x as usize] == (i + 1) as u16 {
                        count += 1;
                        ext = [ext[0].min(x), ext[1].min(y), ext[2].max(x), ext[3].max(y)];
                    }
                }
            }
            let box_px = (count > 0)
                .then(|| [ext[0] as f64 - 0.5, ext[1] as f64 - 0.5, ext[2] as f64 + 0.5, ext[3] as f64 + 0.5]);
            let fraction = if silhouette[i] > 0 { count as f64 / silhouette[i] as f64 } else { 0.0 };
            BirdView { index: i, box_px, visible_fraction: fraction }
        })
        .collect();
    if let Some((std, seed)) = noise {
        add_noise(&mut bgr, std, seed);
    }
    Frame { bgr, bird_id, depth, views }
}

/// Adds zero-mean sensor noise, approximately Gaussian: per channel the sum of three 7-bit
/// uniforms, all nine drawn from one 64-bit hash of the pixel.
fn add_noise(bgr: &mut [u8], std: f64, seed: u64) {
    if std <= 0.0 {
        return;
    }
    // A uniform on {0..127}/127 − 0.5 has variance ≈ 1/12; three of them ≈ 1/4: scale by 2·std.
    let scale = 2.0 * std / 127.0;
    const CHUNK: usize = 4096;
    bgr.par_chunks_mut(3 * CHUNK).enumerate().for_each(|(chunk, px)| {
        for (j, pixel) in px.chunks_mut(3).enumerate() {
            let mut state = seed ^ ((chunk * CHUNK + j) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let bits = super::rng::splitmix64(&mut state);
            for (ch, v) in pixel.iter_mut().enumerate() {
                let b = bits >> (21 * ch);
                let sum = (b & 127) + ((b >> 7) & 127) + ((b >> 14) & 127);
                let n = sum as f64 - 190.5;
                *v = (*v as f64 + scale * n).round().clamp(0.0, 255.0) as u8;
            }
        }
    });
}

/// Without rendering: each bird's view from a depth test on a sparse grid of at most `grid`
/// pixels per box side (every pixel for small boxes — then the result equals the rendered
/// z-buffer's). A fully visible bird gets its exact outline box.
pub fn views_without_render(
    rays: &CameraRays,
    static_view: &StaticView,
    birds: &[BirdShape],
    grid: u32,
) -> Vec<BirdView> {
    let (w, h) = (static_view.width, static_view.height);
    let boxes: Vec<Option<[f64; 4]>> = birds.iter().map(|b| geometric_box(&rays.camera, b)).collect();
    birds
        .iter()
        .enumerate()
        .map(|(i, bird)| {
            let Some(bx) = boxes[i] else {
                return BirdView { index: i, box_px: None, visible_fraction: 0.0 };
            };
            let (x0, y0, x1, y1) = pixel_range(&bx, w, h);
            let side = (x1 - x0 + 1).max(y1 - y0 + 1);
            let step = ((side as f64 / grid.max(1) as f64).ceil() as i64).max(1);
            let others: Vec<usize> = (0..birds.len())
                .filter(|&o| {
                    o != i
                        && boxes[o]
                            .is_some_and(|ob| ob[0] <= bx[2] && ob[2] >= bx[0] && ob[1] <= bx[3] && ob[3] >= bx[1])
                })
                .collect();
            let (mut total, mut seen) = (0usize, 0usize);
            let mut ext = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
            let half = step as f64 / 2.0;
            let mut y = y0;
            while y <= y1 {
                let mut x = x0;
                while x <= x1 {
                    if let Some(ray) = rays.ray(x as f64, y as f64) {
                        if let Some((t, _, _)) = bird.intersect(&ray) {
                            total += 1;
                            let inside = x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h;
                            if inside
                                && (t as f32) < static_view.depth[y as usize * w + x as usize]
                                && others.iter().all(|&o| birds[o].intersect(&ray).is_none_or(|(to, _, _)| to >= t))
                            {
                                seen += 1;
                                let (xf, yf) = (x as f64, y as f64);
                                let r = if step == 1 { 0.5 } else { half };
                                ext = [ext[0].min(xf - r), ext[1].min(yf - r), ext[2].max(xf + r), ext[3].max(yf + r)];
                            }
                        }
                    }
                    x += step;
                }
                y += step;
            }
            if seen == 0 {
                return BirdView { index: i, box_px: None, visible_fraction: 0.0 };
            }
            let image = [-0.5, -0.5, w as f64 - 0.5, h as f64 - 0.5];
            let mut b = if step > 1 && seen == total {
                bx
            } else if step > 1 {
                [ext[0].max(bx[0]), ext[1].max(bx[1]), ext[2].min(bx[2]), ext[3].min(bx[3])]
            } else {
                ext
            };
            b = [b[0].max(image[0]), b[1].max(image[1]), b[2].min(image[2]), b[3].min(image[3])];
            BirdView { index: i, box_px: Some(b), visible_fraction: seen as f64 / total as f64 }
        })
        .collect()
}

/// Projects a point and returns it only when it falls inside the image.
pub fn project_inside(camera: &Camera, p: &Point3<f64>) -> Option<Point2<f64>> {
    camera.project(p).filter(|q| camera.contains(q))
}
